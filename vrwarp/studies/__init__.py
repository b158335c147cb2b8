"""Studies built on the renderer: the accuracy-time study and the scenes it (and the benchmarks) use."""
