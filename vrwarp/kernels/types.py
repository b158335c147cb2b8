"""Device-side argument types, one set per precision (float32 / float64 from one source).

Each concept gets a small ``@wp.struct`` (grid, camera + slabs, transfer function,
lights, shading constants). Structs hold values that change per frame, so moving a
light or editing a transfer function never recompiles anything.
"""


import functools
from types import SimpleNamespace

import warp as wp

DTYPES = {"float32": wp.float32, "float64": wp.float64}


@functools.cache
def types_for(dtype) -> SimpleNamespace:
    """Vector/matrix types and argument structs for ``dtype`` (wp.float32 or wp.float64)."""
    vec3 = wp.types.vector(3, dtype)
    vec4 = wp.types.vector(4, dtype)
    mat33 = wp.types.matrix((3, 3), dtype)
    GridArg = _grid_struct(dtype, vec3)
    ViewArg = _view_struct(dtype, vec3, mat33)
    TransferArg = _transfer_struct(dtype, vec3, vec4)
    LightsArg, ShadeArg = _lighting_structs(dtype, vec3, mat33)
    RayArg, ListArg, LiveEntry = _tile_structs(dtype, vec3)
    return SimpleNamespace(dtype=dtype, vec3=vec3, vec4=vec4, mat33=mat33, RayArg=RayArg, ListArg=ListArg, GridArg=GridArg, ViewArg=ViewArg,
                           LiveEntry=LiveEntry, TransferArg=TransferArg, LightsArg=LightsArg, ShadeArg=ShadeArg)


# The struct builders below are called once per dtype, by types_for only (a second call would make
# new, distinct struct types).

def _grid_struct(dtype, vec3):
    @wp.struct
    class GridArg:
        """The grid's domain and node layout (local units)."""

        lo: vec3  # domain box, closed
        hi: vec3
        inv_spacing: vec3  # uniform grids: 1 / spacing
        node_count: wp.vec3i  # (nx, ny, nz)
        x: wp.array(dtype=dtype)  # node coordinates per axis (all grid kinds)
        y: wp.array(dtype=dtype)
        z: wp.array(dtype=dtype)
        # rectilinear O(1) lookup (device.BucketTable): per axis, uniform buckets over [lo, hi]
        bucket_inv_width: vec3
        bucket_count: wp.vec3i
        # per bucket (split, base): its node (+inf if none) and the nodes in earlier buckets - 1
        # (base < -1: a bucket with several nodes, walked)
        x_bucket: wp.array(dtype=wp.types.vector(2, dtype))
        y_bucket: wp.array(dtype=wp.types.vector(2, dtype))
        z_bucket: wp.array(dtype=wp.types.vector(2, dtype))
        x_cell: wp.array(dtype=wp.types.vector(2, dtype))  # (x[i], 1 / (x[i+1] - x[i])) per cell
        y_cell: wp.array(dtype=wp.types.vector(2, dtype))
        z_cell: wp.array(dtype=wp.types.vector(2, dtype))
        search_step: wp.vec3i  # rectilinear search: the largest power of two <= n - 2 per axis (0: n = 2)
        # rectilinear empty-space pre-test: boxes of 2^shift buckets, 1 where a cell they touch is visible
        bucket_shift: wp.vec3i
        bucket_visible: wp.array3d(dtype=wp.uint8)
        # brick leaping (uniform grids, process 1): per brick of BRICK_CELLS^3 cells, 1 where it (or its
        # one-cell apron) holds a visible cell, and the cells' own visibility for the exact end test;
        # 1-cell placeholders where process 1 does not leap
        brick_visible: wp.array3d(dtype=wp.uint8)
        cell_visible: wp.array3d(dtype=wp.uint8)
        leap: wp.int32  # 1: this frame leaps (the driver decides from the share of visible bricks)
        # RenderSettings(gradient_storage="float16"): the stored node gradients are the true ones over this
        # power of two (so that every gradient above g_eps is a normal float16 number); 1 otherwise
        gradient_scale: dtype
        # a wp.Volume (value_type "nanovdb"): node (i, j, k) lies in tile ((i, j, k) + tile_base) >> 3 of the
        # per-tile visibility (kernels/interp.py value_funcs.cell_shows); 0 otherwise
        tile_base: wp.vec3i

    return GridArg


def _view_struct(dtype, vec3, mat33):
    @wp.struct
    class ViewArg:
        """Camera (world), the world->grid map and the slab planes (rendering model §6)."""

        eye: vec3
        right: vec3
        up: vec3
        forward: vec3
        half_aperture: wp.types.vector(2, dtype)  # expanded apertures / 2, tenths of a unit
        aperture_offset: wp.types.vector(2, dtype)
        focal_length: dtype
        orthographic: wp.int32
        width: wp.int32
        height: wp.int32
        grid_from_world: mat33  # linear part of inverse(world_from_grid)
        grid_from_world_t: vec3  # its translation
        t_near: dtype  # depth of the first plane's slab start
        dt: dtype  # slab spacing, world units
        plane_count: wp.int32
        inv_ref_length: dtype  # 1 / (s * L_ref), world units
        jitter: wp.int32  # 1: each pixel's planes shifted by its hash offset (rendering model §12)
        # clipping (rendering model §13): the crop box (grid-local; the domain when none) and the
        # camera's clipping planes (a, b, c, d) in camera space
        crop_lo: vec3
        crop_hi: vec3
        clip_count: wp.int32
        clip_planes: wp.array(dtype=wp.types.vector(4, dtype))

    return ViewArg


def _transfer_struct(dtype, vec3, vec4):
    @wp.struct
    class TransferArg:
        opacity_x: wp.array(dtype=dtype)  # the opacity knots (empty-space skipping: max opacity on a range)
        opacity_a: wp.array(dtype=dtype)
        constant: wp.int32  # 1: lower knot's value between knots
        log10: wp.int32  # 1: knots are looked up at log10(value)
        opacity_step: wp.int32  # the knot search's first step: the largest power of two <= n - 2 (0: n <= 2)
        opacity_inv_width: wp.array(dtype=dtype)  # 1 / (x[i+1] - x[i]) per interval, formed in float64
        # both knot lists merged: colour, opacity and 1 - opacity (formed in float64: full precision
        # near a = 1) at every knot of either; each is linear between merged knots, so one search
        # finds the interval of all three
        merged_x: wp.array(dtype=dtype)
        merged_inv_width: wp.array(dtype=dtype)
        merged_rgb: wp.array(dtype=vec3)
        merged_a: wp.array(dtype=dtype)
        merged_t: wp.array(dtype=dtype)
        merged_step: wp.int32
        # pre-integrated compositing (rendering model §12), float64 at both precisions, on the merged
        # knots: positions, 1 - opacity, colour, and the running integrals over whole intervals of
        # -ln(1 - a) and of c * -ln(1 - a), leaving out (and counting) the fully opaque ones
        pre_x: wp.array(dtype=wp.float64)
        pre_u: wp.array(dtype=wp.float64)
        pre_lu: wp.array(dtype=wp.float64)  # ln pre_u (0 where pre_u = 0: never read there)
        pre_inv_w: wp.array(dtype=wp.float64)  # 1 / the intervals' widths (0: not a finite normal number)
        pre_rgb: wp.array(dtype=wp.vec3d)
        pre_k0: wp.array(dtype=wp.float64)
        pre_kc: wp.array(dtype=wp.vec3d)
        pre_opaque: wp.array(dtype=wp.int32)
        # gradient opacity (rendering model §13): g(|grad v|) knots, piecewise linear; (0, 1) when none
        gop_x: wp.array(dtype=dtype)
        gop_g: wp.array(dtype=dtype)
        gop_inv_width: wp.array(dtype=dtype)
        gop_step: wp.int32
        # RenderSettings.transfer_table (an approximation): colour and opacity (rgba), and ln(1 - a) floored at
        # device.args.TABLE_LN_FLOOR, at N evenly spaced lookup positions lo + k / inv_h, linear between them;
        # a 2-entry placeholder when off
        table_rgba: wp.array(dtype=vec4)
        table_lt: wp.array(dtype=dtype)
        table_lo: dtype
        table_inv_h: dtype
        table_last: wp.int32  # N - 2: the last interval

    return TransferArg


def _lighting_structs(dtype, vec3, mat33):
    @wp.struct
    class LightsArg:
        """Per-kind light arrays (world units); E already includes colour * intensity."""

        ambient_e: vec3  # sum over ambient lights
        dir_count: wp.int32
        dir_to_light: wp.array(dtype=vec3)  # L = -direction, unit
        dir_e: wp.array(dtype=vec3)
        dir_kd: wp.array(dtype=dtype)
        dir_ks: wp.array(dtype=dtype)
        point_count: wp.int32
        point_pos: wp.array(dtype=vec3)
        point_e: wp.array(dtype=vec3)
        point_rmin: wp.array(dtype=dtype)
        point_kd: wp.array(dtype=dtype)
        point_ks: wp.array(dtype=dtype)
        spot_count: wp.int32
        spot_pos: wp.array(dtype=vec3)
        spot_e: wp.array(dtype=vec3)
        spot_rmin: wp.array(dtype=dtype)
        spot_kd: wp.array(dtype=dtype)
        spot_ks: wp.array(dtype=dtype)
        spot_axis: wp.array(dtype=vec3)  # unit, world
        spot_cone: wp.array(dtype=dtype)  # half-angle, radians
        spot_softness: wp.array(dtype=dtype)
        spot_cos_cone: wp.array(dtype=dtype)  # cos(cone), cos(cone (1 - softness)): the cone tests without acos
        spot_cos_inner: wp.array(dtype=dtype)
        spot_focus: wp.array(dtype=dtype)
        spot_tint: wp.array(dtype=vec3)
        # shadows (rendering model §13): each light's layer of the shadow volume, -1 where unshadowed
        dir_shadow: wp.array(dtype=wp.int32)
        point_shadow: wp.array(dtype=wp.int32)
        spot_shadow: wp.array(dtype=wp.int32)

    @wp.struct
    class ShadeArg:
        ka: dtype
        kd: dtype
        ks: dtype
        shininess: dtype
        shininess_int: wp.int32  # the shininess if a whole number in [0, 1024], else -1
        normal_from_grid: mat33  # inverse-transpose of world_from_grid's linear part
        normal_map_scalar: wp.int32  # 1: normal_from_grid is c * identity with c > 0 (the normal needs no matrix)
        g_eps: dtype  # no normal when |grid-local gradient| <= g_eps
        g_eps_sq: dtype  # g_eps^2: the test |g| <= g_eps without a square root (the same up to rounding)
        eps_t: dtype  # early ray termination threshold
        value_min: dtype  # the volume's smallest and largest value: a MIP (MinIP) ray that meets one is done
        value_max: dtype
        shadow_multiple: wp.int32  # the shadow volume's parts per data cell and axis (RenderSettings.shadow_resolution)
        # RenderSettings.shading = "table": the frame's (D, S) at the (R + 1)^2 nodes of an octahedral map of
        # normal directions (lighting.table_shading; a 2-entry placeholder when the variant reads none)
        table: wp.array(dtype=vec3)
        table_res: wp.int32  # R
        table_half: dtype  # R / 2

    return LightsArg, ShadeArg


def _tile_structs(dtype, vec3):
    @wp.struct
    class RayArg:
        """A tile's per-pixel ray state (process 1); C and T are updated by process 4."""

        origin_world: wp.array(dtype=vec3)  # sample at depth t: origin + t * step
        step_world: wp.array(dtype=vec3)
        origin_grid: wp.array(dtype=vec3)
        step_grid: wp.array(dtype=vec3)
        view_dir: wp.array(dtype=vec3)
        segment_ratio: wp.array(dtype=dtype)  # LEN / (s * L_ref)
        plane_range: wp.array(dtype=wp.vec2i)
        last_plane: wp.array(dtype=wp.int32)  # the range's end, moved up by early ray termination
        color: wp.array(dtype=wp.vec3d)  # float64 accumulators at both precisions
        transmittance: wp.array(dtype=wp.float64)
        # pre-integrated compositing: the segment end (x, u, ln u, interval: preintegrate.end_at) of the
        # ray's sample at plane prev_plane (-1: none yet), and the cell of its last sample when that cell
        # is empty space ((-1, 0, 0): it was not)
        prev_end: wp.array(dtype=wp.vec4d)
        prev_gradient: wp.array(dtype=vec3)  # its gradient (variants with normals)
        prev_plane: wp.array(dtype=wp.int32)
        prev_hidden: wp.array(dtype=wp.vec3i)

    @wp.struct
    class LiveEntry:
        """One live sample of the list (CodePaths.packed_list): one record, so one base and stride to read."""

        pixel: wp.int32
        cell: wp.vec3i
        fraction: vec3  # rendering model §2

    @wp.struct
    class ListArg:
        """A tile's per-plane lists (process 2). Counts stay on the device: no host read per plane."""

        plane_depth: wp.array(dtype=dtype)  # t_k, world units
        entrants: wp.array(dtype=wp.int32)  # the pixels with a plane range, sorted by first plane
        entrants_start: wp.array(dtype=wp.int32)  # entrants [start[k], start[k + 1]) enter at plane k
        active: wp.array(dtype=wp.int32)  # two halves, used alternately by even and odd planes
        counts: wp.array2d(dtype=wp.int32)  # per plane: (live samples, active pixels after it)
        live: wp.array(dtype=wp.int32)  # the live samples' pixels,
        live_cell: wp.array(dtype=wp.vec3i)  # their cells
        live_fraction: wp.array(dtype=vec3)  # and fractions (rendering model §2)
        live_entry: wp.array(dtype=LiveEntry)  # or the three as records (CodePaths.packed_list; the others 1 long)
        clamp_flag: wp.array(dtype=wp.int32)  # paper compositing: set when T was clamped

    return RayArg, ListArg, LiveEntry


@functools.cache
def finite_func(dtype):
    """``isfinite`` inline: Warp's CPU ``wp.isfinite`` is an out-of-line call, too dear per sample."""
    largest = dtype(3.4028234663852886e38 if dtype is wp.float32 else 1.7976931348623157e308)

    @wp.func
    def finite(x: dtype):
        return wp.abs(x) <= largest  # false for inf and NaN

    return finite


@functools.cache
def cast_kernel(src_dtype, dst_dtype):
    @wp.kernel(enable_backward=False, module="unique")
    def cast_values(src: wp.array3d(dtype=src_dtype), dst: wp.array3d(dtype=dst_dtype)):
        i, j, k = wp.tid()
        dst[i, j, k] = dst_dtype(src[i, j, k])

    return cast_values


@functools.cache
def nonfinite_kernel(dtype):
    """Count non-finite values and find the first in C order over [i, j, k]."""

    @wp.kernel(enable_backward=False, module="unique")
    def count_nonfinite(values: wp.array3d(dtype=dtype), count: wp.array(dtype=wp.int32),
                        first: wp.array(dtype=wp.int32)):
        i, j, k = wp.tid()
        if not wp.isfinite(values[i, j, k]):
            wp.atomic_add(count, 0, 1)
            wp.atomic_min(first, 0, (i * values.shape[1] + j) * values.shape[2] + k)

    return count_nonfinite


@functools.cache
def replace_nonfinite_kernel(dtype):
    @wp.kernel(enable_backward=False, module="unique")
    def replace_nonfinite(values: wp.array3d(dtype=dtype), replacement: dtype, out: wp.array3d(dtype=dtype)):
        i, j, k = wp.tid()
        v = values[i, j, k]
        if not wp.isfinite(v):
            v = replacement
        out[i, j, k] = v

    return replace_nonfinite
