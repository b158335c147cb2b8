"""An independent float64 NumPy reference renderer for SPEC.md sections 1-8 and 11.3-11.7.

Independence is the point of this module: it reads only the raw input fields
of vrwarp's scene dataclasses (``Volume.values/grid/world_from_grid``,
``UniformGrid.origin/spacing``, ``RectilinearGrid.x/y/z``, the transfer
function's knots, ``Material.*``, the lights' fields, ``Camera.*`` fields,
``RenderSettings.*``) and re-derives everything else from the SPEC text. It
calls no helper method of the package (no ``axes()``, ``bounds()``,
``basis()``, ``conformed_apertures()``, ``color_at()``, ...).

Structure: small plain functions (camera rays, cell lookup, trilinear and
nearest reconstruction, node gradients, transfer function, lights, shading,
opacity correction, compositing, clipping, shadow rays) that kernel-level tests
can use one by one, and :func:`render_reference`, which strings them together
the way SPEC 6 describes: all pixel rays advance together, one plane parallel to
the screen at a time, front to back (``_Frame`` sets up rays and planes,
``_CompositeSweep`` and ``_BlendSweep`` sweep them).

Interpretations of points where the SPEC leaves room (also noted inline):

* Camera axes are the *normalised* columns of ``world_from_camera``
  (right = col 0, up = col 1, forward = -col 2), used as given (no
  re-orthogonalisation), as SPEC 6 says "the camera's unit axes".
* The sample of ray ``o + s d`` on plane k solves ``dot(o + s d - eye, f) = t_k``,
  i.e. ``s = (t_k - dot(o - eye, f)) / dot(d, f)``; for the orthographic camera
  ``dot(o - eye, f) = 0`` so ``s = t_k``.
* The spot-light cone compares angles in radians (``theta_c`` converted from
  degrees); ``acos`` gets its argument clamped to [-1, 1].
* For a spot, the point-light rule ``L = 0`` at ``r = 0`` gives ``cos_t = 0``;
  that sample gets no diffuse or specular anyway.
* Nearest reconstruction picks, per axis, node i of the cell when
  ``p - x[i] <= x[i+1] - p`` (ties to the lower index), else node i+1.
* ``g_eps`` uses the largest Euclidean norm over all node gradients of the
  whole grid (grid-local units) and the test is on the *interpolated* local
  sample gradient ``|g| <= g_eps``.
* Paper mode: ``T <- T * min(A * LEN/(s L_ref), 1)`` i.e. clamped to at most
  the previous T, applied to every live sample.
* Early termination: on plane k a pixel is live when ``T >= eps_T`` with the T
  left by planes 0..k-1; with ``eps_T = 0`` every in-domain sample is live.
* Effects beyond the paper (SPEC 11, rendering model §13): a sample is *present* when it is in the
  domain and no clipping plane (camera space = ``inv(world_from_camera)`` of the world point) or the
  crop box cuts it off; only present samples are live, and for pre-integration a cut sample ends a run
  of segments like the domain's boundary. Gradient opacity multiplies ``a`` by ``g(|g_local|)`` of the
  same interpolated node gradient as the normals. Shadows: :func:`shadow_transmittance` (a fixed-step
  march of the transfer function's own opacity; no gradient opacity on shadow rays). Blend modes:
  :class:`_BlendSweep` (the colour field's value and the factor g are reduced with the value).

Besides the image, :func:`render_reference` can return diagnostics
(``return_info=True``): per-pixel *margins* to every discontinuity of the
model (domain faces, nearest-node midpoints, constant-TF knots, a hard spot
cone edge, the ``N.L > 0`` specular switch, the early-termination threshold).
Two correct implementations can legitimately differ where a sample sits
within rounding of such a discontinuity; tests use the margins to check that
their scenes avoid that, or to exclude the few pixels where it happens.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = [
    "grid_axes", "world_scale", "unit_distance", "camera_frame", "conform_apertures", "camera_rays",
    "domain_corners", "slab_planes", "find_cell", "trilinear", "nearest_index", "nearest", "node_gradients",
    "max_gradient_norm", "world_gradient", "normals", "tf_eval", "smoothstep", "light_kind", "light_strength",
    "light_terms", "spot_cone_margin", "shade", "opacity_correction", "composite_step", "composite",
    "render_reference", "fragile_pixels", "jitter_offsets", "segment_integral", "composite_segments",
    "SHADOW_STEP_FRACTION", "lookup_position", "gradient_opacity", "clip_plane_values", "crop_box_distance",
    "cut_off", "shadow_transmittance",
]


# ----------------------------------------------------------------------------- volume geometry


def grid_axes(grid, shape) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Node coordinates (float64, local units) per axis, from the grid's raw fields (SPEC 1).

    Uniform: ``x[i] = origin.x + i*spacing.x``; rectilinear: the stored ``x, y, z``.
    """
    if hasattr(grid, "spacing"):
        o = np.asarray(grid.origin, dtype=np.float64)
        h = np.asarray(grid.spacing, dtype=np.float64)
        return tuple(o[a] + np.arange(shape[a], dtype=np.float64) * h[a] for a in range(3))
    axes = tuple(np.asarray(c, dtype=np.float64) for c in (grid.x, grid.y, grid.z))
    for a in range(3):
        assert axes[a].size == shape[a], "rectilinear axis length must match the data shape"
    return axes


def world_scale(world_from_grid) -> float:
    """``s = |det(linear part)|^(1/3)`` (SPEC 4): local lengths times s are world lengths."""
    lin = np.asarray(world_from_grid, dtype=np.float64)[:3, :3]
    return float(abs(np.linalg.det(lin)) ** (1.0 / 3.0))


def unit_distance(transfer, axes) -> float:
    """L_ref in local units: the TF's ``unit_distance``, else the smallest node spacing (SPEC 4)."""
    if transfer.unit_distance is not None:
        return float(transfer.unit_distance)
    return float(min(np.min(np.diff(a)) for a in axes))


def domain_corners(axes, world_from_grid) -> np.ndarray:
    """The 8 corners (8, 3) of the closed domain box, mapped to world by ``world_from_grid``."""
    m = np.asarray(world_from_grid, dtype=np.float64)
    lo = [a[0] for a in axes]
    hi = [a[-1] for a in axes]
    pts = np.array([[hi[0] if n & 1 else lo[0], hi[1] if n & 2 else lo[1], hi[2] if n & 4 else lo[2]]
                    for n in range(8)])
    return pts @ m[:3, :3].T + m[:3, 3]


# ----------------------------------------------------------------------------- camera


def camera_frame(camera):
    """(eye, right, up, forward) in world space from ``world_from_camera`` (SPEC 6, UsdGeom).

    The camera looks down its local -Z with +Y up: right = normalised column 0,
    up = normalised column 1, forward = -(normalised column 2), eye = column 3.
    """
    m = np.asarray(camera.world_from_camera, dtype=np.float64)
    cols = [m[:3, c] / np.linalg.norm(m[:3, c]) for c in range(3)]
    return m[:3, 3].copy(), cols[0], cols[1], -cols[2]


def conform_apertures(hap: float, vap: float, width: int, height: int) -> tuple[float, float]:
    """UsdRender ``expandAperture``: if ``W/H > hap/vap`` then ``hap = vap*W/H``, else ``vap = hap*H/W``."""
    if width / height > hap / vap:
        return vap * width / height, vap
    return hap, hap * height / width


def camera_rays(camera, width: int, height: int):
    """Pixel rays (SPEC 6): ``(origins, directions)``, each float64 (H, W, 3); directions are unit.

    Pixel (col, row), row 0 at the top, through its centre:
    ``ndc_x = 2(col+0.5)/W - 1``, ``ndc_y = 1 - 2(row+0.5)/H``,
    ``fx = ndc_x*hap/2 + hoff``, ``fy = ndc_y*vap/2 + voff`` (apertures conformed).
    Perspective: origin = eye, direction ``normalize(fx/F right + fy/F up + forward)``.
    Orthographic: origin ``eye + 0.1 (fx right + fy up)``, direction = forward.
    """
    eye, right, up, fwd = camera_frame(camera)
    hap, vap = conform_apertures(float(camera.horizontal_aperture), float(camera.vertical_aperture),
                                 width, height)
    col = np.arange(width, dtype=np.float64)
    row = np.arange(height, dtype=np.float64)
    ndc_x = 2.0 * (col + 0.5) / width - 1.0
    ndc_y = 1.0 - 2.0 * (row + 0.5) / height
    fx = (ndc_x * hap / 2.0 + float(camera.horizontal_aperture_offset))[None, :, None]  # (1, W, 1)
    fy = (ndc_y * vap / 2.0 + float(camera.vertical_aperture_offset))[:, None, None]  # (H, 1, 1)
    shape = (height, width, 3)
    if camera.projection == "perspective":
        F = float(camera.focal_length)
        d = fx / F * right + fy / F * up + fwd
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        o = np.broadcast_to(eye, shape).copy()
    elif camera.projection == "orthographic":
        o = eye + 0.1 * (fx * right + fy * up)
        d = np.broadcast_to(fwd, shape).copy()
    else:
        raise ValueError(f"unknown projection {camera.projection!r}")
    return np.ascontiguousarray(o), np.ascontiguousarray(d)


def slab_planes(corners_world, eye, forward, clipping_range, *, dt_world=None, samples_per_ray=None):
    """Slab set-up (SPEC 6): ``(t_near, t_far, dt, K)``, or ``None`` when ``t_far <= t_near``.

    ``t_near/t_far`` are the min/max depth ``dot(q - eye, f)`` of the domain
    corners, clipped to the clipping range. With ``samples_per_ray = N``:
    ``dt = (t_far - t_near)/N`` and exactly N planes (it wins over ``dt_world``);
    otherwise ``K = ceil((t_far - t_near)/dt)``. Plane k sits at
    ``t_near + (k + 0.5) dt``.
    """
    depth = (np.asarray(corners_world) - eye) @ forward
    t_near = max(float(depth.min()), float(clipping_range[0]))
    t_far = min(float(depth.max()), float(clipping_range[1]))
    if not t_far > t_near:
        return None
    if samples_per_ray is not None:
        n = int(samples_per_ray)
        return t_near, t_far, (t_far - t_near) / n, n
    dt = float(dt_world)
    return t_near, t_far, dt, int(math.ceil((t_far - t_near) / dt))


# ----------------------------------------------------------------------------- reconstruction


def find_cell(coords: np.ndarray, p: np.ndarray):
    """Cell index i with ``x[i] <= p < x[i+1]`` (half-open; the last cell also takes ``p == x_last``)
    and the local coordinate ``u = (p - x[i]) / (x[i+1] - x[i])`` (SPEC 2).

    Points outside the domain are clamped into the first/last cell (u outside [0, 1]).
    """
    coords = np.asarray(coords, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64)
    i = np.clip(np.searchsorted(coords, p, side="right") - 1, 0, coords.size - 2)
    u = (p - coords[i]) / (coords[i + 1] - coords[i])
    return i, u


def trilinear(values: np.ndarray, x, y, z, p: np.ndarray) -> np.ndarray:
    """Trilinear interpolation (SPEC 2) of node data at points p (M, 3), local units.

    ``values`` is (nx, ny, nz) or (nx, ny, nz, C) (e.g. node gradients); the
    result is (M,) or (M, C).
    """
    values = np.asarray(values, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    i, u = find_cell(x, p[:, 0])
    j, v = find_cell(y, p[:, 1])
    k, w = find_cell(z, p[:, 2])
    if values.ndim == 4:
        u, v, w = u[:, None], v[:, None], w[:, None]
    out = 0.0
    for di, wu in ((0, 1.0 - u), (1, u)):
        for dj, wv in ((0, 1.0 - v), (1, v)):
            for dk, ww in ((0, 1.0 - w), (1, w)):
                out = out + wu * wv * ww * values[i + di, j + dj, k + dk]
    return out


def nearest_index(coords, p):
    """Per-axis index of the nearest node (ties to the lower index), and the signed distance to the
    cell midpoint relative to the cell width (0 at a tie; used as a robustness margin)."""
    coords = np.asarray(coords, dtype=np.float64)
    i, u = find_cell(coords, p)
    lower = (p - coords[i]) <= (coords[i + 1] - p)
    return np.where(lower, i, i + 1), u - 0.5


def nearest(values: np.ndarray, x, y, z, p: np.ndarray) -> np.ndarray:
    """Nearest-node reconstruction (SPEC 2): the value (or vector) of the nearest node, ties low."""
    values = np.asarray(values, dtype=np.float64)
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    i, _ = nearest_index(x, p[:, 0])
    j, _ = nearest_index(y, p[:, 1])
    k, _ = nearest_index(z, p[:, 2])
    return values[i, j, k]


def _diff_axis(values: np.ndarray, coords: np.ndarray, axis: int) -> np.ndarray:
    d = np.moveaxis(values, axis, 0)
    c = np.asarray(coords, dtype=np.float64)
    shape = (-1,) + (1,) * (d.ndim - 1)
    g = np.empty_like(d)
    g[1:-1] = (d[2:] - d[:-2]) / (c[2:] - c[:-2]).reshape(shape)
    g[0] = (d[1] - d[0]) / (c[1] - c[0])
    g[-1] = (d[-1] - d[-2]) / (c[-1] - c[-2])
    return np.moveaxis(g, 0, axis)


def node_gradients(values: np.ndarray, x, y, z) -> np.ndarray:
    """Node gradients (SPEC 3), float64 (nx, ny, nz, 3), grid-local units.

    Central differences ``(D[i+1]-D[i-1]) / (x[i+1]-x[i-1])`` inside, one-sided at
    both ends; likewise y and z. (Not ``np.gradient``, whose non-uniform
    formula differs.)
    """
    d = np.asarray(values, dtype=np.float64)
    return np.stack([_diff_axis(d, c, a) for a, c in enumerate((x, y, z))], axis=-1)


def max_gradient_norm(node_grads: np.ndarray) -> float:
    """Largest Euclidean norm over all node gradients (``g_eps = 1e-6 *`` this, SPEC 3)."""
    return float(np.max(np.sqrt(np.sum(node_grads * node_grads, axis=-1))))


def world_gradient(g_local: np.ndarray, world_from_grid) -> np.ndarray:
    """Carry local gradients (M, 3) to world: ``g_w = inv(L)^T g`` with L the linear part (SPEC 3)."""
    lin = np.asarray(world_from_grid, dtype=np.float64)[:3, :3]
    return np.asarray(g_local) @ np.linalg.inv(lin)  # row-vector form of inv(L)^T @ g


def normals(g_local: np.ndarray, world_from_grid, view: np.ndarray, g_eps: float):
    """Normals (SPEC 3): ``(N, has_normal)``.

    ``N = -g_w/|g_w|`` flipped to face the viewer when ``dot(N, V) < 0``;
    where the local ``|g| <= g_eps`` the sample has no normal and N is 0 (no NaN).
    """
    g_local = np.asarray(g_local, dtype=np.float64)
    has = np.sqrt(np.sum(g_local * g_local, axis=-1)) > g_eps
    gw = world_gradient(g_local, world_from_grid)
    nrm = np.sqrt(np.sum(gw * gw, axis=-1))
    safe = np.where(has & (nrm > 0), nrm, 1.0)
    n = np.where((has & (nrm > 0))[:, None], -gw / safe[:, None], 0.0)
    flip = np.sum(n * view, axis=-1) < 0
    n = np.where(flip[:, None], -n, n)
    return n, has


# ----------------------------------------------------------------------------- transfer function


def tf_eval(positions, knot_values, v, interpolation: str = "linear") -> np.ndarray:
    """Piecewise transfer-function lookup (SPEC 4) of data values v (any shape).

    ``knot_values`` is (n,) or (n, C). "linear": linear between knots;
    "constant": the lower knot's value (a value exactly at a knot takes that
    knot's). Outside the knots: clamped to the end knots.
    """
    xp = np.asarray(positions, dtype=np.float64).reshape(-1)
    fp = np.asarray(knot_values, dtype=np.float64)
    v = np.asarray(v, dtype=np.float64)
    n = xp.size
    if interpolation == "constant" or n == 1:
        i = np.clip(np.searchsorted(xp, v, side="right") - 1, 0, n - 1)
        return fp[i]
    if interpolation != "linear":
        raise ValueError(f"unknown TF interpolation {interpolation!r}")
    i = np.clip(np.searchsorted(xp, v, side="right") - 1, 0, n - 2)
    t = np.clip((v - xp[i]) / (xp[i + 1] - xp[i]), 0.0, 1.0)
    shape = v.shape + (1,) * (fp.ndim - 1)
    t = t.reshape(shape)
    return (1.0 - t) * fp[i] + t * fp[i + 1]


# ----------------------------------------------------------------------------- lights and shading


def smoothstep(e0: float, e1: float, x):
    """Clamped Hermite ``t*t*(3-2t)``, ``t = clamp((x-e0)/(e1-e0), 0, 1)``; for ``e0 == e1``:
    0 for ``x <= e0`` and 1 for ``x > e0`` (SPEC 5)."""
    x = np.asarray(x, dtype=np.float64)
    if e0 == e1:
        return np.where(x > e0, 1.0, 0.0)
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def light_kind(light) -> str:
    """'ambient', 'directional', 'spot' or 'point', from the light's class name (SpotLight first)."""
    names = [c.__name__ for c in type(light).__mro__]
    for kind, cls in (("spot", "SpotLight"), ("point", "PointLight"),
                      ("directional", "DirectionalLight"), ("ambient", "AmbientLight")):
        if cls in names:
            return kind
    raise TypeError(f"not a vrwarp light: {type(light).__name__}")


def light_strength(light) -> np.ndarray:
    """``E = color * intensity`` (SPEC 10: the Python API's lights carry folded intensities)."""
    return np.asarray(light.color, dtype=np.float64) * float(light.intensity)


def light_terms(light, p: np.ndarray):
    """For a non-ambient light at world points p (M, 3): ``(L, S, E)`` (SPEC 5).

    ``L`` (M, 3) unit vector towards the light (0 where a point/spot light sits
    exactly at the sample), ``S`` (M, 3) the attenuation x shaping factor per
    channel, ``E`` (3,) the strength ``color * intensity``.
    """
    p = np.asarray(p, dtype=np.float64).reshape(-1, 3)
    m = p.shape[0]
    kind = light_kind(light)
    e = light_strength(light)
    if kind == "directional":
        d = np.asarray(light.direction, dtype=np.float64)
        d = d / np.linalg.norm(d)
        return np.broadcast_to(-d, (m, 3)).copy(), np.ones((m, 3)), e
    if kind not in ("point", "spot"):
        raise ValueError(f"light_terms: {kind} lights have no direction")
    pos = np.asarray(light.position, dtype=np.float64)
    delta = pos - p
    r = np.sqrt(np.sum(delta * delta, axis=-1))
    L = np.where((r > 0)[:, None], delta / np.where(r > 0, r, 1.0)[:, None], 0.0)
    r_min = max(float(light.radius), 1e-6)
    atten = 1.0 / np.maximum(r, r_min) ** 2
    S = np.repeat(atten[:, None], 3, axis=1)
    if kind == "spot":
        axis = np.asarray(light.axis, dtype=np.float64)
        axis = axis / np.linalg.norm(axis)
        cos_t = np.sum(-L * axis, axis=-1)
        theta = np.arccos(np.clip(cos_t, -1.0, 1.0))
        theta_c = math.radians(float(light.cone_angle))
        soft = float(light.softness)
        cone = np.where(theta > theta_c, 0.0, 1.0 - smoothstep(theta_c * (1.0 - soft), theta_c, theta))
        ft = np.asarray(light.focus_tint, dtype=np.float64)
        focus = ft + (1.0 - ft) * (np.maximum(cos_t, 0.0) ** float(light.focus))[:, None]
        S = S * cone[:, None] * focus
    return L, S, e


def spot_cone_margin(light, p: np.ndarray) -> np.ndarray:
    """|theta - theta_c| (radians) at points p for a hard-edged (softness 0) spot, else +inf."""
    if light_kind(light) != "spot" or float(light.softness) != 0.0:
        return np.full(np.asarray(p).reshape(-1, 3).shape[0], np.inf)
    L, _, _ = light_terms(light, p)
    axis = np.asarray(light.axis, dtype=np.float64)
    axis = axis / np.linalg.norm(axis)
    theta = np.arccos(np.clip(np.sum(-L * axis, axis=-1), -1.0, 1.0))
    return np.abs(theta - math.radians(float(light.cone_angle)))


def shade(c: np.ndarray, n: np.ndarray, has_normal: np.ndarray, view: np.ndarray, p: np.ndarray,
          lights, material, light_scale=None) -> np.ndarray:
    """Phong shading (SPEC 5) of M samples: returns I (M, 3).

    ``I = ka c sum(ambient E) + sum_l S_l E_l (kd kd_l c max(N.L, 0) + ks ks_l spec_l)``,
    ``spec_l = max(R.V, 0)^n`` if ``N.L > 0`` else 0, ``R = 2(N.L)N - L``, ``0^0 = 1``,
    specular untinted. Samples without a normal get the ambient term only.
    ``light_scale``: per light, None or an (M,) factor on its E (a shadow's transmittance, SPEC 11.4).
    """
    c = np.asarray(c, dtype=np.float64)
    n = np.where(np.asarray(has_normal)[:, None], n, 0.0)
    ka, kd, ks, shin = (float(material.ka), float(material.kd), float(material.ks),
                        float(material.shininess))
    amb = np.zeros(3)
    for light in lights:
        if light_kind(light) == "ambient":
            amb = amb + light_strength(light)
    out = ka * c * amb
    for li, light in enumerate(lights):
        if light_kind(light) == "ambient":
            continue
        L, S, e = light_terms(light, p)
        if light_scale is not None and light_scale[li] is not None:
            S = S * np.asarray(light_scale[li], dtype=np.float64)[:, None]
        nl = np.sum(n * L, axis=-1)
        r = 2.0 * nl[:, None] * n - L
        rv = np.maximum(np.sum(r * view, axis=-1), 0.0)
        spec = np.where(nl > 0, rv ** shin, 0.0)
        diff = kd * float(light.diffuse) * c * np.maximum(nl, 0.0)[:, None]
        out = out + S * e * (diff + ks * float(light.specular) * spec[:, None])
    return out


# ----------------------------------------------------------------------------- compositing


def opacity_correction(a, seg_len, s: float, l_ref: float):
    """``A = (1 - a)^(LEN / (s L_ref))`` (SPEC 4); ``a = 1`` gives ``A = 0``."""
    return (1.0 - np.asarray(a, dtype=np.float64)) ** (np.asarray(seg_len, dtype=np.float64) / (s * l_ref))


def composite_step(C, T, I, a, seg_len, s: float, l_ref: float, mode: str = "physical"):
    """One front-to-back step for live samples (SPEC 6); returns ``(C, T, clamped)``.

    physical: ``A = (1-a)^(LEN/(s L_ref))``, ``C += I (1-A) T``, ``T *= A``.
    paper:    ``A = 1-a``, ``C += I a T``, ``T *= A LEN/(s L_ref)`` clamped to at most the old T;
    ``clamped`` (bool array) says where that clamp acted.
    """
    a = np.asarray(a, dtype=np.float64)
    if mode == "physical":
        A = opacity_correction(a, seg_len, s, l_ref)
        return C + I * ((1.0 - A) * T)[..., None], T * A, np.zeros(np.shape(T), dtype=bool)
    if mode == "paper":
        A = 1.0 - a
        factor = A * (np.asarray(seg_len, dtype=np.float64) / (s * l_ref))
        clamped = factor > 1.0
        return C + I * (a * T)[..., None], T * np.minimum(factor, 1.0), clamped
    raise ValueError(f"unknown compositing mode {mode!r}")


def composite(I, a, seg_len, inside, s: float, l_ref: float, mode: str = "physical", eps_t: float = 1e-4):
    """Composite K planes of P rays front to back: ``I`` (K, P, 3), ``a`` (K, P), ``inside`` (K, P),
    ``seg_len`` (P,) or (K, P). Returns ``(C (P, 3), T (P,))``.

    A sample is live when ``inside`` and the ray's ``T >= eps_t`` (SPEC 6).
    """
    I = np.asarray(I, dtype=np.float64)
    K, P = np.shape(a)
    seg = np.broadcast_to(np.asarray(seg_len, dtype=np.float64), (K, P))
    C = np.zeros((P, 3))
    T = np.ones(P)
    for k in range(K):
        live = np.asarray(inside[k]) & (T >= eps_t)
        c2, t2, _ = composite_step(C[live], T[live], I[k][live], np.asarray(a[k])[live], seg[k][live],
                                   s, l_ref, mode)
        C[live], T[live] = c2, t2
    return C, T


# ----------------------------------------------------------------------------- pre-integration and jitter


PREINT_SUBSAMPLES = 512  # brute-force midpoint sub-samples per segment (error ~ 1/M^2 for smooth TFs)


def jitter_offsets(width: int, height: int) -> np.ndarray:
    """(H*W,) plane offsets in [-1/2, 1/2): the 32-bit hash of rendering model §12 (lowbias32), by pixel index."""
    x = np.arange(width * height, dtype=np.uint64).astype(np.uint32)
    with np.errstate(over="ignore"):
        x ^= x >> np.uint32(16)
        x = (x * np.uint32(0x21F0AAAD)).astype(np.uint32)
        x ^= x >> np.uint32(15)
        x = (x * np.uint32(0x735A2D97)).astype(np.uint32)
        x ^= x >> np.uint32(15)
    return (x >> np.uint32(8)).astype(np.float64) / 16777216.0 - 0.5


def segment_integral(tf, at_front, at_back, subsamples: int | None = None):
    """Brute force for rendering model §12: the value's lookup position linear from ``at_front`` to
    ``at_back`` (arrays); returns (mean of tau' = -ln(1 - a) over the segment, extinction-weighted colour).

    Midpoint sub-samples; a sub-sample of opacity 1 makes the segment opaque (mean inf), its colour the
    first such sub-sample's from the front."""
    subsamples = PREINT_SUBSAMPLES if subsamples is None else subsamples
    t = (np.arange(subsamples) + 0.5) / subsamples
    f = np.asarray(at_front, dtype=np.float64)[:, None]
    b = np.asarray(at_back, dtype=np.float64)[:, None]
    x = np.where(f == b, f, f + t[None, :] * (b - f))
    a = tf_eval(tf.opacity_positions, tf.opacities, x, tf.interpolation)
    c = tf_eval(tf.color_positions, tf.colors, x, tf.interpolation)
    with np.errstate(divide="ignore"):
        tau = -np.log1p(-np.minimum(a, 1.0))
    opaque = np.isinf(tau)
    mean = np.where(opaque.any(axis=1), np.inf, np.where(opaque, 0.0, tau).mean(axis=1))
    weight = np.where(opaque, 0.0, tau)
    total = weight.sum(axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        colour = np.where(total[:, None] > 0, (c * weight[..., None]).sum(axis=1) / total[:, None], 0.0)
    first = np.argmax(opaque, axis=1)
    rows = np.nonzero(opaque.any(axis=1))[0]
    colour[rows] = c[rows, first[rows]]
    return mean, colour


def composite_segments(C, T, I_front, I_back, mean_front, mean_back, ratio, length_front, last):
    """Rendering model §12's compositing at one sample: the segment ending here (``length_front`` of
    LEN), then, where ``last``, the half segment after the ray's last sample."""
    A = np.where(np.isinf(mean_front), 0.0, np.exp(-ratio * length_front * np.where(np.isinf(mean_front), 0, mean_front)))
    C = C + I_front * ((1.0 - A) * T)[:, None]
    T = T * A
    A2 = np.where(last, np.where(np.isinf(mean_back), 0.0, np.exp(-ratio * 0.5 * np.where(np.isinf(mean_back), 0,
                                                                                           mean_back))), 1.0)
    C = C + I_back * ((1.0 - A2) * T)[:, None]
    return C, T * A2


# ----------------------------------------------------------------------------- effects beyond the paper (§13)


# The shadow marcher's fixed step: this fraction of the smallest node spacing (local units), times s in
# world units (rendering model §4). A midpoint rule, so its error falls as the step squared: on the
# shadowed test scenes of tests/beyond_scenes.py, halving the step changes the image by 2.6e-5 at 1/8,
# 4.9e-7 at 1/64 and 1.3e-7 at 1/128, so at 1/128 the marcher's own error is ~2e-7, five times below the
# float64 tolerance of tests/test_beyond_render.py (tests/test_beyond_host.py holds it there).
SHADOW_STEP_FRACTION = 1.0 / 128.0
# How a sample's shadow is computed: "nodes" as vrwarp does (the transmittance to the light at every grid
# node, by the brute force above, then trilinear in the sample's cell: rendering model §13), or "rays"
# (a brute-force shadow ray from every sample: the exact SPEC 11.4 integral, for the accuracy study).
SHADOW_METHOD = "nodes"
# the node march's step in units of s * L_ref, as vrwarp's (RenderSettings.shadow_step): the same midpoints,
# so the two agree to rounding; its error against the fine march is what the accuracy study measures
NODE_SHADOW_STEP = 0.5


def lookup_position(tf, v) -> np.ndarray:
    """Where the knots are looked up (SPEC 4): the value, or log10 of it for ``scale="log10"`` (values <= 0: -inf)."""
    if getattr(tf, "scale", "linear") == "log10":
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(v > 0, np.log10(np.where(v > 0, v, 1.0)), -np.inf)
    return v


def gradient_opacity(tf, g_local: np.ndarray) -> np.ndarray:
    """g(|grad v|) (SPEC 11.5) of local sample gradients (M, 3): linear between the knots, clamped outside
    (always linear); ones without gradient-opacity knots."""
    positions = getattr(tf, "gradient_opacity_positions", None)
    if positions is None:
        return np.ones(np.shape(g_local)[0])
    norm = np.sqrt(np.sum(g_local * g_local, axis=-1))
    return tf_eval(positions, tf.gradient_opacities, norm, "linear")


def clip_plane_values(camera, p_world: np.ndarray) -> np.ndarray:
    """(M, n): ``a x + b y + c z + d`` of each clipping plane at the camera-space points of world points p
    (SPEC 11.6). Camera space is the camera's local space, ``inv(world_from_camera) @ [p, 1]``."""
    planes = np.asarray(getattr(camera, "clipping_planes", ()), dtype=np.float64).reshape(-1, 4)
    cam_from_world = np.linalg.inv(np.asarray(camera.world_from_camera, dtype=np.float64))
    q = np.asarray(p_world, dtype=np.float64).reshape(-1, 3) @ cam_from_world[:3, :3].T + cam_from_world[:3, 3]
    return q @ planes[:, :3].T + planes[:, 3]


def crop_box_distance(crop_box, p_local: np.ndarray) -> np.ndarray:
    """Box distance of local points (M, 3) to the crop box: <= 0 inside the closed box (SPEC 11.6)."""
    lo = np.asarray(crop_box[0], dtype=np.float64)
    hi = np.asarray(crop_box[1], dtype=np.float64)
    return np.max(np.maximum(lo - p_local, p_local - hi), axis=-1)


def cut_off(scene, p_world: np.ndarray, p_local: np.ndarray) -> np.ndarray:
    """(M,) bool: the samples a clipping plane or the crop box cuts off (SPEC 11.6)."""
    cut = np.zeros(np.shape(p_local)[0], dtype=bool)
    if getattr(scene.camera, "clipping_planes", ()):
        cut |= np.any(clip_plane_values(scene.camera, p_world) < 0.0, axis=-1)
    if getattr(scene, "crop_box", None) is not None:
        cut |= crop_box_distance(scene.crop_box, p_local) > 0.0
    return cut


def _exit_distance(p_local, d_local, lo, hi) -> np.ndarray:
    """World length along the ray ``p + t d`` (d: local displacement per world length) to the box's boundary
    (p inside the closed box; 0 where it is on a face it leaves by)."""
    with np.errstate(divide="ignore", invalid="ignore"):
        t_lo = (lo - p_local) / d_local
        t_hi = (hi - p_local) / d_local
    t_axis = np.where(d_local != 0.0, np.maximum(t_lo, t_hi), np.inf)
    return np.maximum(np.min(t_axis, axis=-1), 0.0)


def shadow_transmittance(values, axes, world_from_grid, tf, l_ref: float, light, p_world, *, recon=None,
                         step_fraction: float | None = None, step_world: float | None = None) -> np.ndarray:
    """(M,) ``exp(-integral of tau)`` from world points p toward ``light`` (SPEC 11.4), by brute force.

    ``tau(v) = -ln(1 - a(v)) / (s L_ref)`` per world length, ``a`` the transfer function's own opacity of
    the reconstructed value: the shadow ray carries no gradient opacity (it would need a gradient at every
    step of every shadow ray, and a shadow that depends on the lit point's viewing transfer function
    only; gradient opacity is a way to *see* boundaries, not matter that absorbs differently). The segment
    ends at the domain's boundary (directional: against the light's direction) or, for point and spot
    lights, at the light if that comes first; nothing outside the domain absorbs. A fixed step of
    ``step_fraction`` (default :data:`SHADOW_STEP_FRACTION`) of the smallest node spacing, midpoint rule.
    """
    recon = trilinear if recon is None else recon
    step_fraction = SHADOW_STEP_FRACTION if step_fraction is None else step_fraction
    p = np.asarray(p_world, dtype=np.float64).reshape(-1, 3)
    m = np.asarray(world_from_grid, dtype=np.float64)
    lin_inv = np.linalg.inv(m[:3, :3])
    s = world_scale(m)
    lo, hi = np.array([a[0] for a in axes]), np.array([a[-1] for a in axes])
    if light_kind(light) == "directional":
        d = np.asarray(light.direction, dtype=np.float64)
        to_light = np.broadcast_to(-d / np.linalg.norm(d), p.shape)
        reach = np.full(p.shape[0], np.inf)
    else:
        delta = np.asarray(light.position, dtype=np.float64) - p
        reach = np.sqrt(np.sum(delta * delta, axis=-1))
        to_light = np.where((reach > 0)[:, None], delta / np.where(reach > 0, reach, 1.0)[:, None], 0.0)
    p_local = (p - m[:3, 3]) @ lin_inv.T
    d_local = to_light @ lin_inv.T
    length = np.minimum(_exit_distance(p_local, d_local, lo, hi), reach)
    h = step_fraction * float(min(np.min(np.diff(a)) for a in axes)) * s if step_world is None else step_world
    n = np.ceil(length / h).astype(np.int64)
    step = np.where(n > 0, length / np.maximum(n, 1), 0.0)
    j = np.arange(int(n.max()) if n.size else 0)
    on = j[None, :] < n[:, None]  # (M, steps): the midpoints of each point's segment, all in one lookup
    t = (j[None, :] + 0.5) * step[:, None]
    q = p_local[:, None, :] + t[..., None] * d_local[:, None, :]
    v = recon(values, *axes, q[on])
    a = tf_eval(tf.opacity_positions, tf.opacities, lookup_position(tf, v), tf.interpolation)
    with np.errstate(divide="ignore"):
        tau = np.zeros(on.shape)
        tau[on] = -np.log1p(-np.minimum(a, 1.0)) / (s * l_ref)
    with np.errstate(invalid="ignore"):  # an opaque midpoint (tau = inf) with step 0 cannot happen: n > 0 there
        optical = np.sum(tau, axis=1) * step
    return np.exp(-optical)


# ----------------------------------------------------------------------------- the renderer


def _setting(settings, name, default):
    return getattr(settings, name, default) if settings is not None else default


MARGINS = ("face", "nearest", "tf_knot", "cone", "n_dot_l", "termination", "clip", "blend")


class _Frame:
    """What one reference frame derives from the scene's raw fields before its sweep (SPEC 1-6, 11)."""

    def __init__(self, scene, settings):
        self.scene, self.settings = scene, settings
        self.width, self.height = int(settings.width), int(settings.height)
        vol, tf, cam = scene.volume, scene.transfer, scene.camera
        self.values = np.asarray(vol.values, dtype=np.float64)
        self.axes = grid_axes(vol.grid, self.values.shape)
        self.m_wg = np.asarray(vol.world_from_grid, dtype=np.float64)
        self.lin_inv = np.linalg.inv(self.m_wg[:3, :3])
        self.s = world_scale(self.m_wg)
        self.l_ref = unit_distance(tf, self.axes)
        self.lo = np.array([a[0] for a in self.axes])
        self.hi = np.array([a[-1] for a in self.axes])
        self.extent = float(np.max(self.hi - self.lo))
        if settings.interpolation not in ("trilinear", "nearest"):
            raise ValueError(f"unknown interpolation {settings.interpolation!r}")
        self.recon = trilinear if settings.interpolation == "trilinear" else nearest
        color_volume = getattr(scene, "color_volume", None)
        self.color_values = None if color_volume is None else np.asarray(color_volume.values, dtype=np.float64)
        self.clipping = bool(getattr(cam, "clipping_planes", ())) or getattr(scene, "crop_box", None) is not None
        self._rays(cam)
        self._slabs(cam)

    def _rays(self, cam):
        self.eye, _, _, self.fwd = camera_frame(cam)
        orig, dirs = camera_rays(cam, self.width, self.height)
        self.P = self.width * self.height
        self.orig = orig.reshape(self.P, 3)
        self.dirs = dirs.reshape(self.P, 3)
        self.cos_df = self.dirs @ self.fwd  # dot(d, f) > 0
        self.base = (self.orig - self.eye) @ self.fwd  # dot(o - eye, f): 0 (orthographic: to rounding)
        jitter = _setting(self.settings, "jitter", False)
        self.jitter = jitter_offsets(self.width, self.height) if jitter else np.zeros(self.P)

    def _slabs(self, cam):
        sd = self.settings.sampling_distance if self.settings.sampling_distance is not None else self.l_ref
        self.slabs = slab_planes(domain_corners(self.axes, self.m_wg), self.eye, self.fwd, cam.clipping_range,
                                 dt_world=float(sd) * self.s, samples_per_ray=self.settings.samples_per_ray)
        self.info = {"s": self.s, "l_ref": self.l_ref, "t_near": None, "t_far": None, "dt": None, "n_planes": 0}
        if self.slabs is not None:
            t_near, t_far, dt, n_planes = self.slabs
            self.info.update(t_near=t_near, t_far=t_far, dt=dt, n_planes=n_planes)
            self.seg_len = dt / self.cos_df if cam.projection == "perspective" else np.full(self.P, dt)

    def plane_points(self, k):
        """Plane k's samples: world and local points, box distance, in the domain, and present (in the
        domain and not cut off, SPEC 11.6)."""
        t_near, _, dt, _ = self.slabs
        tk = t_near + (k + 0.5 + self.jitter) * dt  # per ray: jitter moves its planes (rendering model §12)
        ray_s = (tk - self.base) / self.cos_df
        pw = self.orig + ray_s[:, None] * self.dirs
        pl = (pw - self.m_wg[:3, 3]) @ self.lin_inv.T
        box = np.max(np.maximum(self.lo - pl, pl - self.hi), axis=-1)  # <= 0 inside the closed box
        inside = box <= 0.0
        present = inside & ~cut_off(self.scene, pw, pl) if self.clipping else inside
        return pw, pl, box, inside, present

    def colour_lookup(self, q, v):
        """Where the TF colour is looked up at local points q: the value, or the colour field's (SPEC 11.7)."""
        w = v if self.color_values is None else self.recon(self.color_values, *self.axes, q)
        return lookup_position(self.scene.transfer, w)

    def clip_margin(self, pw, pl):
        """Relative distance of samples to the clipping planes and crop-box faces."""
        out = np.full(pl.shape[0], np.inf)
        planes = np.asarray(getattr(self.scene.camera, "clipping_planes", ()), dtype=np.float64).reshape(-1, 4)
        if planes.size:
            dist = np.abs(clip_plane_values(self.scene.camera, pw)) / np.linalg.norm(planes[:, :3], axis=-1)
            out = np.minimum(out, np.min(dist, axis=-1) / (self.s * self.extent))
        if getattr(self.scene, "crop_box", None) is not None:
            out = np.minimum(out, np.abs(crop_box_distance(self.scene.crop_box, pl)) / self.extent)
        return out

    def image(self, rgb, alpha):
        return np.concatenate([rgb, alpha[:, None]], axis=1).reshape(self.height, self.width, 4)


class _CompositeSweep:
    """SPEC 6's front-to-back sweep (physical, paper or pre-integrated compositing) with the effects of
    SPEC 11.4-11.7: one plane at a time over all rays, only the live samples processed."""

    def __init__(self, fr: _Frame):
        self.fr = fr
        scene, P = fr.scene, fr.P
        self.tf, self.mat, self.lights = scene.transfer, scene.material, scene.lights
        self.mode = fr.settings.compositing
        self.eps_t = float(fr.settings.early_termination)
        self.shading = bool(self.mat.shading)
        self.need_normals = self.shading and any(light_kind(l) != "ambient" for l in self.lights)
        self.has_go = getattr(self.tf, "gradient_opacity_positions", None) is not None
        if self.mode == "preintegrated" and (self.has_go or fr.color_values is not None):
            raise ValueError("pre-integrated compositing has no gradient opacity or colour field (rendering model §13)")
        need_grads = self.need_normals or self.has_go
        self.grads = node_gradients(fr.values, *fr.axes) if need_grads else None
        self.g_eps = 1e-6 * max_gradient_norm(self.grads) if self.need_normals else 0.0
        self.shadowed = [self.shading and light_kind(l) != "ambient" and bool(getattr(l, "shadows", False))
                         for l in self.lights]
        self.knots = np.concatenate([np.asarray(self.tf.color_positions, float),
                                     np.asarray(self.tf.opacity_positions, float)])
        self.vrange = float(fr.values.max() - fr.values.min()) or 1.0
        self.C, self.T = np.zeros((P, 3)), np.ones(P)
        self.margins = {k: np.full(P, np.inf) for k in MARGINS}
        self.paper_clamped = False
        self.terminated = np.zeros(P, dtype=bool)  # present but dead by termination
        # pre-integration: the lookup position, world point and gradient of each ray's sample on the last
        # plane (planes with present samples are consecutive, so the sample before a live one is the last plane's)
        self.prev_at = np.full(P, np.nan)
        self.prev_present = np.zeros(P, dtype=bool)
        self.prev_pw = np.zeros((P, 3))
        self.prev_g = np.zeros((P, 3))

    def run(self):
        for k in range(self.fr.slabs[3]):
            self.plane(k)
        return self

    def _min_margin(self, name, idx, value):
        self.margins[name][idx] = np.minimum(self.margins[name][idx], value)

    def plane(self, k):
        fr, tf = self.fr, self.tf
        pw, pl, box, _, present = fr.plane_points(k)
        has_prev, self.prev_present = self.prev_present, present
        if self.eps_t > 0:
            tm = np.abs(self.T - self.eps_t) / self.eps_t
            self._min_margin("termination", present, tm[present])
        live = present & (self.T >= self.eps_t)
        self.terminated |= present & ~live
        idx = np.nonzero(live)[0]
        if idx.size == 0:
            return
        q = pl[idx]
        self._geometry_margins(idx, pw, pl, q, box)
        v = fr.recon(fr.values, *fr.axes, q)
        if tf.interpolation == "constant":
            self._min_margin("tf_knot", idx, np.min(np.abs(v[:, None] - self.knots[None, :]), axis=1) / self.vrange)
        at = lookup_position(tf, v)  # where the knots are looked up
        col = tf_eval(tf.color_positions, tf.colors, fr.colour_lookup(q, v), tf.interpolation)
        a = tf_eval(tf.opacity_positions, tf.opacities, at, tf.interpolation)
        g = fr.recon(self.grads, *fr.axes, q) if self.grads is not None else None
        if self.has_go:
            a = a * gradient_opacity(tf, g)  # before the unit-distance correction (SPEC 11.5)
        if self.mode == "preintegrated":
            self._preintegrated(k, idx, pw, at, g, has_prev[idx])
        else:
            I = self._shade_point(idx, pw, col, g)
            c2, t2, cl = composite_step(self.C[idx], self.T[idx], I, a, fr.seg_len[idx], fr.s, fr.l_ref, self.mode)
            self.C[idx], self.T[idx] = c2, t2
            self.paper_clamped |= bool(np.any(cl))
        self.prev_at[:] = np.nan
        self.prev_at[idx] = at
        self.prev_pw = pw

    def _geometry_margins(self, idx, pw, pl, q, box):
        fr = self.fr
        self._min_margin("face", idx, np.abs(box[idx]) / fr.extent)
        if fr.settings.interpolation == "nearest":
            self._min_margin("nearest", idx, np.min(np.stack([np.abs(nearest_index(c, q[:, a])[1])
                                                              for a, c in enumerate(fr.axes)]), axis=0))
        if fr.clipping:
            self._min_margin("clip", idx, fr.clip_margin(pw[idx], pl[idx]))

    def _light_scale(self, p):
        """Per light: the shadow's transmittance at world points p (SPEC 11.4), or None (unshadowed)."""
        if not any(self.shadowed):
            return None
        fr = self.fr
        if SHADOW_METHOD == "rays":
            return [shadow_transmittance(fr.values, fr.axes, fr.m_wg, self.tf, fr.l_ref, light, p, recon=fr.recon)
                    if on else None for light, on in zip(self.lights, self.shadowed)]
        # "nodes" (rendering model §13, vrwarp's method): the brute force at every grid node, then trilinear
        # in the sample's cell
        if not hasattr(self, "_node_shadows"):
            # RenderSettings.shadow_resolution: each cell cut into m equal parts per axis
            m = int(getattr(fr.settings, "shadow_resolution", 1))
            self._shadow_axes = tuple(
                np.append((a[:-1, None] + np.diff(a)[:, None] * (np.arange(m) / m)[None, :]).reshape(-1), a[-1])
                if m > 1 and a.size > 1 else a for a in (np.asarray(c, dtype=np.float64) for c in fr.axes))
            x, y, z = self._shadow_axes
            nodes_local = np.stack(np.meshgrid(x, y, z, indexing="ij"), axis=-1).reshape(-1, 3)
            nodes_world = nodes_local @ fr.m_wg[:3, :3].T + fr.m_wg[:3, 3]
            self._node_shadows = [
                shadow_transmittance(fr.values, fr.axes, fr.m_wg, self.tf, fr.l_ref, light, nodes_world,
                                     recon=trilinear,
                                     step_world=getattr(fr.settings, "shadow_step", NODE_SHADOW_STEP) * fr.s * fr.l_ref
                                     ).reshape(x.size, y.size, z.size) if on else None
                for light, on in zip(self.lights, self.shadowed)]
        p_local = (np.asarray(p, dtype=np.float64).reshape(-1, 3) - fr.m_wg[:3, 3]) @ fr.lin_inv.T
        return [trilinear(t, *self._shadow_axes, p_local) if t is not None else None for t in self._node_shadows]

    def _normals(self, idx, g):
        view = -self.fr.dirs[idx]
        if self.need_normals:
            nrm, has = normals(g, self.fr.m_wg, view, self.g_eps)
        else:
            nrm, has = np.zeros((idx.size, 3)), np.zeros(idx.size, dtype=bool)
        return view, nrm, has

    def _shade_point(self, idx, pw, col, g):
        """I of point samples (SPEC 5, shadows 11.4), and the margins of the lighting's switches."""
        if not self.shading:
            return col
        view, nrm, has = self._normals(idx, g)
        p = pw[idx]
        self._light_margins(idx, p, nrm, has)
        return shade(col, nrm, has, view, p, self.lights, self.mat, self._light_scale(p))

    def _light_margins(self, idx, p, nrm, has):
        for light in self.lights:
            if light_kind(light) == "spot":
                self._min_margin("cone", idx, spot_cone_margin(light, p))
            if light_kind(light) != "ambient" and float(self.mat.ks) > 0 and float(light.specular) > 0:
                L, _, _ = light_terms(light, p)
                self._min_margin("n_dot_l", idx, np.where(has, np.abs(np.sum(nrm * L, axis=-1)), np.inf))

    def _preintegrated(self, k, idx, pw, at, g, has_front):
        """Rendering model §12: the segment ending at each live sample, lit at its middle; a cut sample
        ends a run of segments as the domain's boundary does (rendering model §13)."""
        fr, tf = self.fr, self.tf
        front = np.where(has_front, self.prev_at[idx], at)
        mean_f, col = segment_integral(tf, front, at)
        mean_b, col_b = segment_integral(tf, at, at)
        n_planes = fr.slabs[3]
        last = ~fr.plane_points(k + 1)[4][idx] if k + 1 < n_planes else np.ones(idx.size, dtype=bool)
        length_f = np.where(has_front, 1.0, 0.5)
        I, I_b = col, col_b
        if self.shading:
            view, nrm, has = self._normals(idx, g)
            p_seg = np.where(has_front[:, None], 0.5 * (self.prev_pw[idx] + pw[idx]), pw[idx])
            n_seg, has_seg = nrm, has
            if self.need_normals:  # the segment lit with the mean of its ends' gradients
                g_seg = np.where(has_front[:, None], 0.5 * (self.prev_g[idx] + g), g)
                n_seg, has_seg = normals(g_seg, fr.m_wg, view, self.g_eps)
                self.prev_g[idx] = g
            I = shade(col, n_seg, has_seg, view, p_seg, self.lights, self.mat, self._light_scale(p_seg))
            I_b = shade(col_b, nrm, has, view, pw[idx], self.lights, self.mat, self._light_scale(pw[idx]))
            self._light_margins(idx, pw[idx], nrm, has)
        self.C[idx], self.T[idx] = composite_segments(self.C[idx], self.T[idx], I, I_b, mean_f, mean_b,
                                                      fr.seg_len[idx] / (fr.s * fr.l_ref), length_f, last)


class _BlendSweep:
    """SPEC 11.3: one value per ray from its present samples (mip: the largest, minip: the smallest,
    average: their mean), shown with its raw TF colour and opacity, unshaded; no early termination.

    The colour field's value and the gradient-opacity factor g(|grad v|) are reduced with the value: mip
    and minip take them at the sample where the value is first (front to back) the largest / smallest,
    average takes their means over the same samples.
    """

    def __init__(self, fr: _Frame):
        self.fr, self.tf = fr, fr.scene.transfer
        self.mode = _setting(fr.settings, "blend", "composite")
        self.has_go = getattr(self.tf, "gradient_opacity_positions", None) is not None
        self.grads = node_gradients(fr.values, *fr.axes) if self.has_go else None
        P = fr.P
        self.count = np.zeros(P)
        self.value = np.full(P, np.nan)  # the running best (mip, minip) or sum (average)
        self.colour_value = np.zeros(P)
        self.factor = np.ones(P)  # gradient opacity's g(|grad v|)
        self.margins = {k: np.full(P, np.inf) for k in MARGINS}
        self.vrange = float(fr.values.max() - fr.values.min()) or 1.0

    def run(self):
        for k in range(self.fr.slabs[3]):
            self.plane(k)
        return self

    def plane(self, k):
        fr = self.fr
        pw, pl, box, _, present = fr.plane_points(k)
        idx = np.nonzero(present)[0]
        if idx.size == 0:
            return
        q = pl[idx]
        self.margins["face"][idx] = np.minimum(self.margins["face"][idx], np.abs(box[idx]) / fr.extent)
        if fr.clipping:
            self.margins["clip"][idx] = np.minimum(self.margins["clip"][idx], fr.clip_margin(pw[idx], pl[idx]))
        v = fr.recon(fr.values, *fr.axes, q)
        w = v if fr.color_values is None else fr.recon(fr.color_values, *fr.axes, q)
        g = gradient_opacity(self.tf, fr.recon(self.grads, *fr.axes, q)) if self.has_go else np.ones(idx.size)
        self._reduce(idx, v, w, g)

    def _reduce(self, idx, v, w, g):
        first = self.count[idx] == 0
        self.count[idx] += 1
        if self.mode == "average":
            self.value[idx] = np.where(first, v, self.value[idx] + v)
            self.colour_value[idx] += w
            self.factor[idx] = np.where(first, g, self.factor[idx] + g)
            return
        best = self.value[idx]
        if (self.fr.color_values is not None or self.has_go) and np.any(~first):
            gap = np.where(first, np.inf, np.abs(v - best) / self.vrange)  # a near tie can switch the sample
            self.margins["blend"][idx] = np.minimum(self.margins["blend"][idx], gap)
        better = first | ((v > best) if self.mode == "mip" else (v < best))  # strict: the first one wins ties
        sel = idx[better]
        self.value[sel], self.colour_value[sel], self.factor[sel] = v[better], w[better], g[better]

    def result(self):
        """(rgb, alpha) per ray: ``exposure (c(v*) a(v*) + (1 - a(v*)) background)``, alpha ``a(v*)``;
        the background with alpha 0 where a ray has no present sample."""
        fr, tf = self.fr, self.tf
        found = self.count > 0
        n = np.maximum(self.count, 1.0)
        mean = self.mode == "average"
        v = np.where(found, self.value / n if mean else self.value, 0.0)
        w = self.colour_value / n if mean else self.colour_value
        a = tf_eval(tf.opacity_positions, tf.opacities, lookup_position(tf, v), tf.interpolation)
        if self.has_go:
            a = a * (self.factor / n if mean else self.factor)
        c = tf_eval(tf.color_positions, tf.colors, lookup_position(tf, w), tf.interpolation)
        a = np.where(found, a, 0.0)
        background = np.asarray(fr.settings.background, dtype=np.float64)
        rgb = float(fr.scene.camera.exposure_scale) * (c * a[:, None] + (1.0 - a)[:, None] * background)
        return rgb, a


def render_reference(scene, settings, *, return_info: bool = False):
    """Render ``scene`` with ``settings`` per SPEC 1-8 and 11 in float64: (H, W, 4) linear RGB + alpha.

    With ``return_info=True`` returns ``(image, info)`` where info holds the slab
    set-up (``t_near, t_far, dt, n_planes``), ``s``, ``l_ref``, ``paper_clamped``
    (bool: the paper-mode clamp acted somewhere), ``terminated`` (H, W bool: the
    ray stopped on early termination before its last in-domain sample), and
    ``margins``: a dict of (H, W) per-pixel minimum distances to the model's
    discontinuities over the pixel's live samples (``inf`` where none):

    * ``face``: box distance to the domain boundary (local units) / largest box extent;
    * ``nearest``: |u - 0.5| of the nearest-node choice (nearest mode only);
    * ``tf_knot``: |v - knot| / data value range for constant-TF knots (constant mode only);
    * ``cone``: |theta - theta_c| in radians for hard-edged spots;
    * ``n_dot_l``: |N.L| where the specular switch ``N.L > 0`` matters (ks > 0);
    * ``termination``: |T - eps_T| / eps_T on in-domain planes (eps_T > 0 only);
    * ``clip``: distance to a clipping plane or a crop-box face / the box's extent (world or local);
    * ``blend``: |v - best so far| / value range where mip / minip pick the sample of a second quantity
      (a colour field, gradient opacity).
    """
    fr = _Frame(scene, settings)
    blend = _setting(settings, "blend", "composite")
    background = np.asarray(settings.background, dtype=np.float64)
    exposure = float(scene.camera.exposure_scale)
    if blend != "composite":
        sweep = _BlendSweep(fr).run() if fr.slabs is not None else None
        if sweep is not None:
            rgb, alpha = sweep.result()
        else:
            rgb, alpha = np.broadcast_to(exposure * background, (fr.P, 3)), np.zeros(fr.P)
        margins = sweep.margins if sweep is not None else {k: np.full(fr.P, np.inf) for k in MARGINS}
        state = {"paper_clamped": False, "terminated": np.zeros(fr.P, dtype=bool), "margins": margins}
    else:
        sweep = _CompositeSweep(fr)
        if fr.slabs is not None:
            sweep.run()
        rgb = exposure * (sweep.C + sweep.T[:, None] * background)
        alpha = 1.0 - sweep.T
        state = {"paper_clamped": sweep.paper_clamped, "terminated": sweep.terminated, "margins": sweep.margins}
    img = fr.image(rgb, alpha)
    if not return_info:
        return img
    info = dict(fr.info)
    info["paper_clamped"] = state["paper_clamped"]
    info["terminated"] = state["terminated"].reshape(fr.height, fr.width)
    info["margins"] = {k: m.reshape(fr.height, fr.width) for k, m in state["margins"].items()}
    return img, info


def fragile_pixels(info, rel: float) -> np.ndarray:
    """(H, W) bool: pixels with a live sample within ``rel`` of a discontinuity (see render_reference).

    ``rel`` is compared with each margin in its own units (relative distances,
    radians, |N.L|, relative T); pick it a few orders above the precision's rounding.
    """
    out = None
    for m in info["margins"].values():
        f = m < rel
        out = f if out is None else (out | f)
    return out
