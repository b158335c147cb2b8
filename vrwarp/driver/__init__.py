"""The driver: a frame's plan (planes, tiles) and its launches. Used by :class:`vrwarp.renderer.Renderer`."""
