"""One launch per process and plane (the GPU path): each kernel runs one of sweep.py's @wp.func bodies.

On a GPU every process is its own launch with one worker per item (a pixel, a candidate
or a list entry); the CPU runs the same functions for a whole tile in one launch
(``sweep.tile_kernel``). The entrant sort is a counting sort in two launches here,
with the exclusive prefix sum between them on the host side.
"""


import functools
from dataclasses import replace

import warp as wp

from .keys import GRID_UNIFORM, CodePaths, EffectSet
from .interp import value_dtype
from .sweep import advance_func, node_dtype, ray_setup_func, resolve_func, shade_func
from .types import DTYPES, types_for


@functools.cache
def ray_setup_kernel(dtype, clipping: bool = False, leap: bool = False):
    """Process 1 as its own launch (GPUs; the CPU runs a whole tile in one launch, see sweep.py)."""
    T = types_for(dtype)
    vec3 = T.vec3
    setup_pixels = ray_setup_func(dtype, clipping, leap)

    @wp.kernel(enable_backward=False, module="unique")
    def setup_rays(
        view: T.ViewArg,
        grid: T.GridArg,
        tile: wp.vec4i,
        pixel_count: wp.int32,
        stride: wp.int32,  # launch dim (worker loops: see sweep.advance_func)
        plane_depth: wp.array(dtype=dtype),  # t_k of every plane
        # outputs
        origin_world_out: wp.array(dtype=vec3),
        step_world_out: wp.array(dtype=vec3),
        origin_grid_out: wp.array(dtype=vec3),
        step_grid_out: wp.array(dtype=vec3),
        view_dir_out: wp.array(dtype=vec3),
        segment_ratio_out: wp.array(dtype=dtype),
        plane_range_out: wp.array(dtype=wp.vec2i),
        color_out: wp.array(dtype=wp.vec3d),
        transmittance_out: wp.array(dtype=wp.float64),
        prev_plane_out: wp.array(dtype=wp.int32),
    ):
        setup_pixels(view, grid, tile, pixel_count, wp.tid(), stride, plane_depth, origin_world_out, step_world_out,
                     origin_grid_out, step_grid_out, view_dir_out, segment_ratio_out, plane_range_out, color_out,
                     transmittance_out, prev_plane_out)

    return setup_rays


@functools.cache
def entrant_kernels(dtype):
    """Bucket pixels by the first plane of their range (a counting sort in two launches)."""

    @wp.kernel(enable_backward=False, module="unique")
    def count_entrants(
        plane_range_in: wp.array(dtype=wp.vec2i),
        # outputs
        per_plane_out: wp.array(dtype=wp.int32),
    ):
        pixel = wp.tid()
        r = plane_range_in[pixel]
        if r[0] <= r[1]:
            wp.atomic_add(per_plane_out, r[0], 1)

    @wp.kernel(enable_backward=False, module="unique")
    def scatter_entrants(
        plane_range_in: wp.array(dtype=wp.vec2i),
        cursor: wp.array(dtype=wp.int32),  # exclusive prefix sum of the counts; advanced here
        # outputs
        entrants_out: wp.array(dtype=wp.int32),
    ):
        pixel = wp.tid()
        r = plane_range_in[pixel]
        if r[0] <= r[1]:
            slot = wp.atomic_add(cursor, r[0], 1)
            entrants_out[slot] = pixel

    return count_entrants, scatter_entrants


@functools.cache
def advance_kernel(dtype, grid_kind: str = GRID_UNIFORM, skip_empty: bool = True, orthographic: bool = False,
                   segments: bool = False, blend_keys: tuple = (), code: CodePaths = CodePaths()):
    """One plane of process 2 as its own launch (GPUs; the CPU runs the whole sweep in one, see sweep.py)."""
    T = types_for(dtype)
    advance_plane = advance_func(dtype, grid_kind, skip_empty, orthographic, segments=segments, **dict(blend_keys),
                                 code=code)
    value_t = value_dtype(dtype, dict(blend_keys).get("value_type", ""))

    @wp.kernel(enable_backward=False, module="unique")
    def advance_samples(
        plane: wp.int32,
        stride: wp.int32,  # the launch dim
        grid: T.GridArg,
        rays: T.RayArg,
        cell_visible: wp.array3d(dtype=wp.uint8),  # read only with skip_empty
        cell_bound: wp.array3d(dtype=dtype),  # read only by mip/minip
        values: wp.array3d(dtype=value_t),  # read only by the blend modes that process 2 takes at once
        color_values: wp.array3d(dtype=dtype),  # likewise, with a colour field
        shade: T.ShadeArg,  # likewise: the value range
        # outputs
        lists: T.ListArg,
    ):
        advance_plane(plane, wp.tid(), stride, grid, rays, cell_visible, lists, cell_bound, values, color_values,
                      shade)

    return advance_samples


@functools.cache
def shade_composite_kernel(effects: EffectSet, code: CodePaths = CodePaths(packed_nodes=False),
                           skip_empty: bool = False):
    """One plane of processes 2-4 as its own launch (GPUs; the CPU runs the whole sweep in one, see sweep.py);
    ``code``: CodePaths, without packed_nodes (a CPU snippet); ``skip_empty``: as shade_func's."""
    dtype = DTYPES[effects.precision]
    T = types_for(dtype)
    shade_plane = shade_func(effects, replace(code, packed_nodes=False), skip_empty)
    node_t = node_dtype(effects)
    value_t = value_dtype(dtype, getattr(effects, "value_type", ""))

    @wp.kernel(enable_backward=False, module="unique")
    def shade_composite_samples(
        plane: wp.int32,
        stride: wp.int32,  # the launch dim
        grid: T.GridArg,
        values: wp.array3d(dtype=value_t),
        nodes: wp.array3d(dtype=node_t),  # (node gradient, value); read only by variants that need it
        color_values: wp.array3d(dtype=dtype),  # the colour field; read only by variants that need it
        shadow: wp.array4d(dtype=dtype),  # shadowed lights' transmittance at the nodes; likewise
        tf: T.TransferArg,
        lights: T.LightsArg,
        shade: T.ShadeArg,
        lists: T.ListArg,
        # outputs
        rays: T.RayArg,  # C and T
    ):
        shade_plane(plane, wp.tid(), stride, grid, values, nodes, tf, lights, shade, rays, lists, color_values,
                    shadow)

    return shade_composite_samples


@functools.cache
def resolve_kernel(dtype, blend: str = "composite", gradient_opacity: bool = False):
    """Process 5 (in memory) as its own launch (GPUs; the CPU runs a whole tile in one, see sweep.py)."""
    T = types_for(dtype)
    resolve_pixels = resolve_func(dtype, False, blend, gradient_opacity)

    @wp.kernel(enable_backward=False, module="unique")
    def resolve_pixels_kernel(
        tile: wp.vec4i,
        exposure: dtype,
        background: T.vec3,
        tf: T.TransferArg,  # blend modes: the pixel from v*
        color_in: wp.array(dtype=wp.vec3d),
        transmittance_in: wp.array(dtype=wp.float64),
        pixel_count: wp.int32,
        stride: wp.int32,  # launch dim (worker loops: see sweep.advance_func)
        # outputs
        rgba_out: wp.array2d(dtype=wp.vec4f),  # (H, W) RGBA
    ):
        resolve_pixels(tile, exposure, background, tf, color_in, transmittance_in, pixel_count, wp.tid(), stride,
                       rgba_out)

    return resolve_pixels_kernel
