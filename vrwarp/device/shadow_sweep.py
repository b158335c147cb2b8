"""The host side of the sheared shadow sweep for directional lights (rendering model §13): the lattice of
rays parallel to the light and the launches of :func:`vrwarp.kernels.shadows.sheared_kernels`, layer by layer."""

from __future__ import annotations

import math

import numpy as np
import warp as wp

from ..kernels.interp import value_type_of
from ..kernels.shadows import sheared_kernels

__all__ = ["SHEAR_RAYS_PER_NODE", "sweep_axis", "sheared_sweep"]


def sweep_axis(to_light_local: np.ndarray, axes) -> int:
    """The grid axis the sweep runs along: the one the light's direction crosses the most layers per length
    (its local component over the axis' mean spacing)."""
    per_layer = [abs(float(d)) * (a.size - 1) / float(a[-1] - a[0]) if a.size > 1 else 0.0
                 for d, a in zip(to_light_local, axes)]
    return int(np.argmax(per_layer))


SHEAR_RAYS_PER_NODE = 4  # at most this many rays per shadow-node spacing on a rectilinear axis (its smallest spacing)


def sheared_sweep(values, visible, grid_arg, tf_arg, host_axes, axes, d_local, step_world: float, inv_ref: float,
                  kind: str, T, device, layer: int, out) -> None:
    """Layer ``layer`` of ``out``: a directional light's shadow volume by the sheared sweep (host side of
    :func:`sheared_kernels`). ``host_axes``/``axes``: the shadow nodes per axis (numpy, device); ``d_local``:
    toward the light, grid-local per world length."""
    major = sweep_axis(d_local, host_axes)
    ax_b, ax_c = [a for a in range(3) if a != major]
    xa = host_axes[major]
    n = xa.size
    order = list(range(n - 1, -1, -1)) if d_local[major] > 0 else list(range(n))
    x_start, x_end = float(xa[order[0]]), float(xa[order[-1]])
    lattice = []  # per transverse axis: (origin at the start layer, spacing, count, ratio)
    for ax in (ax_b, ax_c):
        x = host_axes[ax]
        lo, hi = float(x[0]), float(x[-1])
        spacing = float(np.min(np.diff(x)))
        spacing = max(spacing, (hi - lo) / (SHEAR_RAYS_PER_NODE * (x.size - 1)))
        ratio = float(d_local[ax] / d_local[major])
        shift_end = (x_end - x_start) * ratio  # how far the rays move across the layers
        origin = lo - math.ceil(max(shift_end, 0.0) / spacing) * spacing
        count = int(math.ceil((hi - min(shift_end, 0.0) - origin) / spacing)) + 2
        lattice.append((origin, spacing, count, ratio))
    (org_b, d_b, n_b, r_b), (org_c, d_c, n_c, r_c) = lattice
    ray_layer, resample = sheared_kernels(T.dtype, kind, value_type_of(values))
    rays = wp.empty((n, n_b, n_c), dtype=T.dtype, device=device)
    prev = -1
    for a in order:
        x_a = float(xa[a])
        shift = x_a - x_start
        to_prev = (float(xa[prev]) - x_a) / float(d_local[major]) if prev >= 0 else -1.0
        wp.launch(ray_layer, dim=(n_b, n_c),
                  inputs=[grid_arg, values, visible, tf_arg, T.vec3(*d_local), step_world, inv_ref, major, ax_b, ax_c,
                          T.dtype(x_a), float(to_prev), T.dtype(org_b + shift * r_b), T.dtype(org_c + shift * r_c),
                          T.dtype(d_b), T.dtype(d_c), int(a), int(prev)],
                  outputs=[rays], device=device)
        prev = a
    wp.launch(resample, dim=out.shape[1:],
              inputs=[*axes, major, ax_b, ax_c, x_start, r_b, r_c, org_b, org_c, d_b, d_c, rays, layer],
              outputs=[out], device=device)
