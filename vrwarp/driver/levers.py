"""Benchmark switches, as a value a Renderer holds (no Warp import: the package stays cheap to import)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Levers:
    """Each turns an optimisation off to measure what it buys (benchmarks/bench.py --suite levers).
    None of them changes the image beyond rounding."""

    empty_space_skipping: bool = True
    brick_leaping: bool = True  # process 1 cuts each ray's planes to its visible bricks (uniform grids, physical)
    fused_sweep: bool = True  # CPU: a whole tile in one launch
    keep_rays: bool = True  # a frame with the tile's last view keeps its rays (process 1 skipped)
    gpu_style_launches: bool = False  # with fused_sweep off: one worker per item, as on a GPU (tests)
    # kernel code paths (kernels.keys.CodePaths; docs/performance.md's levers 1, 2, 3 and 5), bit-identical
    packed_nodes: bool = True  # CPU tile kernel: the vec4 node trilinear as packed SIMD
    unrolled_search: bool = True  # knot and cell search unrolled to a fixed depth, no short-circuit branch
    packed_list: bool = True  # the live list as one array of (pixel, cell, fraction) records
    batched_shading: bool = True  # CPU tile kernel: the plane's list work in batches of short stages
    batched_candidates: bool = True  # CPU tile kernel: process 2's candidates in batches, without a branch
    avx512: bool = True  # batches: explicit AVX-512 vectors where the CPU has them (else the portable loops)

    def code_paths(self):
        from ..kernels.keys import CodePaths  # keys imports no Warp

        return CodePaths(packed_nodes=self.packed_nodes, unrolled_search=self.unrolled_search,
                         packed_list=self.packed_list, batched_shading=self.batched_shading,
                         batched_candidates=self.batched_candidates, avx512=self.avx512)
