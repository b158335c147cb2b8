"""The NumPy peer: a vectorized slab sweep of a vrwarp scene, written from SPEC sections 2-6.

It shares nothing with vrwarp's Warp kernels: it reads the scene description (volume,
transfer function, material, lights, camera) and does the arithmetic itself, plane by
plane over all pixels at once (Takei's vector loop, with NumPy arrays as the vectors):

  per plane k (depth t_k = t_near + (k + 0.5) dt):
    the still-open pixels' sample points -> closed-box test -> trilinear value (8-corner gather)
    -> TF colour/opacity (piecewise linear) -> samples with opacity 0 are dropped (they change nothing)
    -> trilinear of the precomputed node gradients -> normal -> Phong (ambient, directional, point, spot)
    -> opacity correction A = (1 - a)^(LEN / (s L_ref)) -> C += I (1 - A) T, T *= A
    -> pixels with T < eps_T leave the open list (early ray termination)

float32 arithmetic (the TF lookup goes through np.interp in float64). Gradients are computed
once per volume, as vrwarp caches them on the device. Only identity grid-to-world
transforms are handled (every benchmark scene has one).
"""

from __future__ import annotations

import math

import numpy as np

F32 = np.float32


def node_gradients(values: np.ndarray, axes) -> np.ndarray:
    """SPEC 3: central differences over node coordinates, one-sided at the two ends; shape (nx, ny, nz, 3)."""
    d = np.asarray(values, dtype=np.float32)
    g = np.empty(d.shape + (3,), dtype=np.float32)
    for a, x in enumerate(axes):
        x = np.asarray(x, dtype=np.float64)
        v = np.moveaxis(d, a, 0)
        out = np.empty(v.shape, dtype=np.float32)
        shape = (-1, 1, 1)
        out[1:-1] = (v[2:] - v[:-2]) / (x[2:] - x[:-2]).reshape(shape)
        out[0] = (v[1] - v[0]) / (x[1] - x[0])
        out[-1] = (v[-1] - v[-2]) / (x[-1] - x[-2])
        g[..., a] = np.moveaxis(out, 0, a)
    return g


def _smoothstep(e0, e1, x):
    if e0 == e1:
        return (x > e0).astype(F32)
    t = np.clip((x - e0) / (e1 - e0), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


class NumpySlabRenderer:
    """Precomputes the volume's gradients; ``render()`` returns float32 (H, W, 4) like vrwarp.render."""

    def __init__(self, scene, settings):
        vol = scene.volume
        if not np.allclose(vol.world_from_grid, np.eye(4)):
            raise NotImplementedError("peers_numpy handles identity grid-to-world transforms only")
        if settings.compositing != "physical" or settings.interpolation != "trilinear":
            raise NotImplementedError("peers_numpy does physical compositing with trilinear reconstruction")
        self.scene, self.settings = scene, settings
        values = np.ascontiguousarray(vol.host_values(), dtype=np.float32)
        self.shape = values.shape
        self.axes = [np.asarray(a, dtype=np.float64) for a in vol.axes()]
        self.uniform = all(np.allclose(np.diff(a), a[1] - a[0]) for a in self.axes)
        self.values = values.reshape(-1)
        grads = node_gradients(values, self.axes)
        self.gradients = grads.reshape(-1, 3)
        gmax = 0.0
        for i in range(0, self.gradients.shape[0], 1 << 20):  # in chunks: no float64 copy of the whole field
            g = self.gradients[i:i + (1 << 20)].astype(np.float64)
            gmax = max(gmax, float(np.sqrt((g * g).sum(axis=1)).max()))
        self.g_eps = F32(1e-6 * gmax)
        nx, ny, nz = self.shape
        self.corner_offsets = np.array([(dx * ny + dy) * nz + dz for dx in (0, 1) for dy in (0, 1) for dz in (0, 1)])
        self.lo = np.array([a[0] for a in self.axes], dtype=F32)
        self.hi = np.array([a[-1] for a in self.axes], dtype=F32)
        # L_ref: the TF's unit distance, else the smallest node spacing (SPEC 4)
        u = scene.transfer.unit_distance
        self.l_ref = float(u) if u is not None else min(float(np.diff(a).min()) for a in self.axes)
        self.stats: dict = {}

    # ------------------------------------------------------------------ reconstruction

    def _cells(self, p: np.ndarray):
        """Cell index and fractional position per axis (SPEC 2, half-open, last cell takes x_last)."""
        idx, frac = [], []
        for a, x in enumerate(self.axes):
            n = x.size
            if self.uniform:
                f = (p[:, a] - F32(x[0])) / F32(x[1] - x[0])
                i = np.clip(np.floor(f).astype(np.int64), 0, n - 2)
                u = f - i.astype(F32)
            else:
                i = np.clip(np.searchsorted(x, p[:, a], side="right") - 1, 0, n - 2)
                x0 = x[i].astype(F32)
                u = (p[:, a] - x0) / (x[i + 1].astype(F32) - x0)
            idx.append(i)
            frac.append(u.astype(F32))
        nx, ny, nz = self.shape
        base = (idx[0] * ny + idx[1]) * nz + idx[2]
        return base, frac

    def _weights(self, frac):
        u, v, w = frac
        wx = (1 - u, u)
        wy = (1 - v, v)
        wz = (1 - w, w)
        return [wx[a] * wy[b] * wz[c] for a in (0, 1) for b in (0, 1) for c in (0, 1)]

    # ------------------------------------------------------------------ frame

    def render(self) -> np.ndarray:
        scene, st = self.scene, self.settings
        cam, tf, mat = scene.camera, scene.transfer, scene.material
        W, H = st.width, st.height
        eye, right, up, fwd = (np.asarray(a, dtype=np.float64) for a in cam.basis())
        hap, vap = cam.conformed_apertures(W, H)
        col = (np.arange(W) + 0.5) * 2.0 / W - 1.0
        row = 1.0 - (np.arange(H) + 0.5) * 2.0 / H
        ndc_x, ndc_y = np.meshgrid(col, row)  # (H, W), row 0 at the top
        fx = (ndc_x * hap / 2 + cam.horizontal_aperture_offset).reshape(-1, 1)
        fy = (ndc_y * vap / 2 + cam.vertical_aperture_offset).reshape(-1, 1)
        npix = W * H
        if cam.projection == "orthographic":
            origin = eye + 0.1 * (fx * right + fy * up)
            direction = np.broadcast_to(fwd, (npix, 3)).copy()
        else:
            d = fx / cam.focal_length * right + fy / cam.focal_length * up + fwd
            direction = d / np.linalg.norm(d, axis=1, keepdims=True)
            origin = np.broadcast_to(eye, (npix, 3)).copy()
        cos_f = direction @ fwd  # dot(d, f)
        depth0 = (origin - eye) @ fwd

        # slabs (SPEC 6): the box's depth range, clipped
        lo, hi = self.lo.astype(np.float64), self.hi.astype(np.float64)
        corners = np.array([[(lo, hi)[a][0], (lo, hi)[b][1], (lo, hi)[c][2]]
                            for a in (0, 1) for b in (0, 1) for c in (0, 1)])
        depths = (corners - eye) @ fwd
        near, far = cam.clipping_range
        t_near, t_far = max(depths.min(), near), min(depths.max(), far)
        image = np.zeros((npix, 4), dtype=np.float32)
        bg = np.asarray(st.background, dtype=np.float32)
        if not t_far > t_near:
            image[:, :3] = cam.exposure_scale * bg
            return image.reshape(H, W, 4)
        s = 1.0  # identity transform: world_scale 1
        if st.samples_per_ray is not None:
            planes = st.samples_per_ray
            dt = (t_far - t_near) / planes
        else:
            dt = (st.sampling_distance if st.sampling_distance is not None else self.l_ref) * s
            planes = max(1, math.ceil((t_far - t_near) / dt))
        exponent = (dt / cos_f / (s * self.l_ref)).astype(F32)  # LEN / (s L_ref) per pixel

        # rays that touch the box at all (slab test with a margin; the per-plane test is exact)
        with np.errstate(divide="ignore", invalid="ignore"):
            inv = 1.0 / direction
            t0 = (lo - origin) * inv
            t1 = (hi - origin) * inv
        tmin = np.nanmax(np.minimum(t0, t1), axis=1)
        tmax = np.nanmin(np.maximum(t0, t1), axis=1)
        open_px = np.nonzero(tmax >= tmin - 1e-3)[0]

        o32, d32 = origin.astype(F32), direction.astype(F32)
        scale32 = (1.0 / cos_f).astype(F32)
        d0_32 = depth0.astype(F32)
        C = np.zeros((npix, 3), dtype=F32)
        T = np.ones(npix, dtype=F32)
        eps_t = F32(st.early_termination)
        ka, kd, ks, shin = (F32(v) for v in (mat.ka, mat.kd, mat.ks, mat.shininess))
        shading = mat.shading
        lights = self._lights() if shading else None
        lo32, hi32 = self.lo, self.hi
        live_total = opaque_total = 0

        for k in range(planes):
            if open_px.size == 0:
                break
            t_k = F32(t_near + (k + 0.5) * dt)
            px = open_px
            p = o32[px] + d32[px] * ((t_k - d0_32[px]) * scale32[px])[:, None]
            inside = np.all((p >= lo32) & (p <= hi32), axis=1)
            px, p = px[inside], p[inside]
            live_total += px.size
            if px.size == 0:
                continue
            base, frac = self._cells(p)
            wts = self._weights(frac)
            val = np.zeros(px.size, dtype=F32)
            for off, wgt in zip(self.corner_offsets, wts):
                val += wgt * self.values[base + off]
            x = tf.lookup_position(val) if tf.scale != "linear" else val
            alpha = np.interp(x, tf.opacity_positions, tf.opacities).astype(F32) if tf.interpolation == "linear" \
                else tf.opacity_at(val).astype(F32)
            keep = alpha > 0
            if not keep.all():
                px, p, val, x, alpha, base = px[keep], p[keep], val[keep], x[keep], alpha[keep], base[keep]
                wts = [w_[keep] for w_ in wts]
            opaque_total += px.size
            if px.size:
                if tf.interpolation == "linear":
                    c = np.stack([np.interp(x, tf.color_positions, tf.colors[:, ch])
                                  for ch in range(3)], axis=1).astype(F32)
                else:
                    c = tf.color_at(val).astype(F32)
                if shading:
                    I = self._shade(c, p, d32[px], base, wts, ka, kd, ks, shin, lights)
                else:
                    I = c
                A = np.power(F32(1.0) - alpha, exponent[px])
                Tp = T[px]
                C[px] += I * ((F32(1.0) - A) * Tp)[:, None]
                T[px] = Tp * A
            if eps_t > 0:
                open_px = open_px[T[open_px] >= eps_t]

        image[:, :3] = F32(cam.exposure_scale) * (C + T[:, None] * bg)
        image[:, 3] = F32(1.0) - T
        self.stats = {"planes": planes, "samples_nominal": npix * planes, "samples_live": live_total,
                      "samples_opaque": opaque_total, "dt": dt, "t_near": t_near, "t_far": t_far}
        return image.reshape(H, W, 4)

    # ------------------------------------------------------------------ shading (SPEC 5)

    def _lights(self):
        from vrwarp.scene import AmbientLight, DirectionalLight, SpotLight

        amb = np.zeros(3, dtype=F32)
        others = []
        for light in self.scene.lights:
            E = np.asarray(light.strength, dtype=F32)
            if isinstance(light, AmbientLight):
                amb += E
            elif isinstance(light, DirectionalLight):
                others.append(("dir", E, light, -np.asarray(light.direction, dtype=F32)))
            else:
                if light.radius > 0:
                    E = E * F32(math.pi * light.radius ** 2)
                kind = "spot" if isinstance(light, SpotLight) else "point"
                others.append((kind, E, light, np.asarray(light.position, dtype=F32)))
        return amb, others

    def _shade(self, c, p, d, base, wts, ka, kd, ks, shin, lights):
        amb, others = lights
        I = (ka * c) * amb
        if not others or (kd == 0 and ks == 0):
            return I
        g = np.zeros((base.size, 3), dtype=F32)
        for off, wgt in zip(self.corner_offsets, wts):
            g += wgt[:, None] * self.gradients[base + off]
        gl = np.sqrt((g * g).sum(axis=1))
        has_n = gl > self.g_eps
        N = -g / np.where(has_n, gl, F32(1.0))[:, None]
        V = -d
        flip = (N * V).sum(axis=1) < 0
        N[flip] = -N[flip]
        for kind, E, light, vec in others:
            if kind == "dir":
                L = np.broadcast_to(vec, N.shape)
                S = None
            else:
                Lv = vec - p
                r = np.sqrt((Lv * Lv).sum(axis=1))
                L = Lv / np.where(r > 0, r, F32(1.0))[:, None]
                L[r == 0] = 0
                r_min = F32(max(light.radius, 1e-6))
                S = F32(1.0) / np.maximum(r, r_min) ** 2
                if kind == "spot":
                    axis = np.asarray(light.axis, dtype=F32)
                    cos_t = np.clip(-(L * axis).sum(axis=1), -1.0, 1.0)
                    theta = np.degrees(np.arccos(cos_t))
                    tc, soft = light.cone_angle, light.softness
                    cone = np.where(theta > tc, F32(0.0), F32(1.0) - _smoothstep(tc * (1 - soft), tc, theta))
                    ft = np.asarray(light.focus_tint, dtype=F32)
                    focus = ft + (1 - ft) * (np.maximum(cos_t, 0) ** F32(light.focus))[:, None]
                    S = (cone * S)[:, None] * focus
            nl = (N * L).sum(axis=1)
            nl = np.where(has_n, nl, F32(0.0))
            diff = kd * F32(light.diffuse) * c * np.maximum(nl, 0)[:, None]
            R = 2 * nl[:, None] * N - L
            rv = np.maximum((R * V).sum(axis=1), 0)
            spec = np.where(nl > 0, np.power(rv, shin), F32(0.0))
            term = E * (diff + (ks * F32(light.specular) * spec)[:, None])
            if S is not None:
                term = term * (S if S.ndim == 2 else S[:, None])
            I = I + term.astype(F32)
        return I
