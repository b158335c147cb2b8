"""In-situ rendering: a buoyant smoke plume simulated in Warp, rendered while it runs.

Shows: a small 3-D fluid solver written as Warp kernels (semi-Lagrangian advection of
velocity, smoke density and temperature; buoyancy; vorticity confinement; a Jacobi
pressure projection that keeps the flow nearly divergence-free) and ONE ``vrwarp.Volume``
built over the simulation's density ``wp.array3d``. The renderer reads that array in
place: after each batch of steps the script calls ``volume.updated()`` (so the renderer
recomputes gradients and value ranges) and renders a frame with an orbiting camera. No
copy through NumPy, no file in between.

Per rendered frame it prints the simulation time (the steps since the last frame) next to
the render time, and a summary at the end.

Command: python examples/insitu_smoke.py --size 64 --steps 64 --every 4 --out out/insitu/smoke.####.png
(the frames can be made into a movie with e.g. ``ffmpeg -i out/insitu/smoke.%04d.png smoke.mp4``).

Units: the domain is the box [-0.5, 0.5] x [0, 1] x [-0.5, 0.5] (y up), velocities are in
domain lengths per second, one step is ``--dt`` seconds. Density is dimensionless, 0 (clear
air) .. 1 (the source's density); advection with trilinear interpolation never leaves that range.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import vrwarp as vr

import warp as wp  # noqa: E402

wp.init()


# ----------------------------------------------------------------------------- kernels
# Index space: cell (i, j, k) of an n^3 grid, spacing h = 1/(n-1); j is up.


@wp.func
def _corner(n: int, x: float):
    """(lower index, fraction) of a clamped sample position along one axis."""
    x = wp.clamp(x, 0.0, float(n - 1))
    i = wp.min(int(wp.floor(x)), n - 2)
    return i, x - float(i)


@wp.func
def sample(f: wp.array3d(dtype=Any), p: wp.vec3):
    """Trilinear sample of a scalar or vec3 grid at grid-index point p."""
    i, fx = _corner(f.shape[0], p[0])
    j, fy = _corner(f.shape[1], p[1])
    k, fz = _corner(f.shape[2], p[2])
    c00 = wp.lerp(f[i, j, k], f[i + 1, j, k], fx)
    c10 = wp.lerp(f[i, j + 1, k], f[i + 1, j + 1, k], fx)
    c01 = wp.lerp(f[i, j, k + 1], f[i + 1, j, k + 1], fx)
    c11 = wp.lerp(f[i, j + 1, k + 1], f[i + 1, j + 1, k + 1], fx)
    return wp.lerp(wp.lerp(c00, c10, fy), wp.lerp(c01, c11, fy), fz)


@wp.func
def clamped(f: wp.array3d(dtype=float), i: int, j: int, k: int):
    """f at a clamped index: a zero-gradient (Neumann) boundary."""
    return f[wp.clamp(i, 0, f.shape[0] - 1), wp.clamp(j, 0, f.shape[1] - 1), wp.clamp(k, 0, f.shape[2] - 1)]


@wp.func
def clamped_vec(f: wp.array3d(dtype=wp.vec3), i: int, j: int, k: int):
    return f[wp.clamp(i, 0, f.shape[0] - 1), wp.clamp(j, 0, f.shape[1] - 1), wp.clamp(k, 0, f.shape[2] - 1)]


@wp.kernel
def add_source(density: wp.array3d(dtype=float), temperature: wp.array3d(dtype=float),
               velocity: wp.array3d(dtype=wp.vec3), centre: wp.vec3, radius: float, jet: wp.vec3,
               seed: int):
    """A warm, smoky ball near the floor, with a little noise and a slowly turning jet."""
    i, j, k = wp.tid()
    d = wp.length(wp.vec3(float(i), float(j), float(k)) - centre) / radius
    if d < 1.0:
        s = 1.0 - d * d
        state = wp.rand_init(seed, (i * density.shape[1] + j) * density.shape[2] + k)
        s = s * (0.75 + 0.25 * wp.randf(state))
        density[i, j, k] = wp.max(density[i, j, k], s)
        temperature[i, j, k] = wp.max(temperature[i, j, k], s)
        velocity[i, j, k] = velocity[i, j, k] + s * jet


@wp.kernel
def advect_vector(src: wp.array3d(dtype=wp.vec3), vel: wp.array3d(dtype=wp.vec3), dst: wp.array3d(dtype=wp.vec3),
                  dt_over_h: float):
    i, j, k = wp.tid()
    p = wp.vec3(float(i), float(j), float(k)) - vel[i, j, k] * dt_over_h
    dst[i, j, k] = sample(src, p)


@wp.kernel
def advect_scalar(src: wp.array3d(dtype=float), vel: wp.array3d(dtype=wp.vec3), dst: wp.array3d(dtype=float),
                  dt_over_h: float, keep: float):
    i, j, k = wp.tid()
    p = wp.vec3(float(i), float(j), float(k)) - vel[i, j, k] * dt_over_h
    dst[i, j, k] = keep * sample(src, p)


@wp.kernel
def curl(vel: wp.array3d(dtype=wp.vec3), inv_2h: float, out: wp.array3d(dtype=wp.vec3)):
    i, j, k = wp.tid()
    dx = (clamped_vec(vel, i + 1, j, k) - clamped_vec(vel, i - 1, j, k)) * inv_2h
    dy = (clamped_vec(vel, i, j + 1, k) - clamped_vec(vel, i, j - 1, k)) * inv_2h
    dz = (clamped_vec(vel, i, j, k + 1) - clamped_vec(vel, i, j, k - 1)) * inv_2h
    out[i, j, k] = wp.vec3(dy[2] - dz[1], dz[0] - dx[2], dx[1] - dy[0])


@wp.kernel
def forces(vel: wp.array3d(dtype=wp.vec3), vort: wp.array3d(dtype=wp.vec3), density: wp.array3d(dtype=float),
           temperature: wp.array3d(dtype=float), buoyancy: float, weight: float, confinement: float, h: float,
           dt: float):
    """Buoyancy (warm air rises, smoke is heavy) plus vorticity confinement (puts back the swirl
    numerical diffusion takes out)."""
    i, j, k = wp.tid()
    n = vel.shape[0]
    f = wp.vec3(0.0, buoyancy * temperature[i, j, k] - weight * density[i, j, k], 0.0)
    if i > 0 and j > 0 and k > 0 and i < n - 1 and j < vel.shape[1] - 1 and k < vel.shape[2] - 1:
        eta = wp.vec3(wp.length(vort[i + 1, j, k]) - wp.length(vort[i - 1, j, k]),
                      wp.length(vort[i, j + 1, k]) - wp.length(vort[i, j - 1, k]),
                      wp.length(vort[i, j, k + 1]) - wp.length(vort[i, j, k - 1]))
        norm = wp.length(eta)
        if norm > 1e-6:
            f = f + confinement * h * wp.cross(eta / norm, vort[i, j, k])
    vel[i, j, k] = vel[i, j, k] + dt * f


@wp.kernel
def walls(vel: wp.array3d(dtype=wp.vec3)):
    """No flow through the box's faces (closed box: the smoke spreads under the ceiling)."""
    i, j, k = wp.tid()
    if i == 0 or j == 0 or k == 0 or i == vel.shape[0] - 1 or j == vel.shape[1] - 1 or k == vel.shape[2] - 1:
        vel[i, j, k] = wp.vec3(0.0, 0.0, 0.0)


@wp.kernel
def divergence(vel: wp.array3d(dtype=wp.vec3), inv_2h: float, div: wp.array3d(dtype=float)):
    i, j, k = wp.tid()
    div[i, j, k] = inv_2h * (clamped_vec(vel, i + 1, j, k)[0] - clamped_vec(vel, i - 1, j, k)[0]
                             + clamped_vec(vel, i, j + 1, k)[1] - clamped_vec(vel, i, j - 1, k)[1]
                             + clamped_vec(vel, i, j, k + 1)[2] - clamped_vec(vel, i, j, k - 1)[2])


@wp.kernel
def jacobi(p: wp.array3d(dtype=float), div: wp.array3d(dtype=float), h2: float, out: wp.array3d(dtype=float)):
    """One Jacobi sweep of div(grad p) = div(u), zero normal gradient at the walls.

    Both div and grad are central differences over 2h on this collocated grid, so the Laplacian
    that matches them exactly is the wide one (neighbours at +-2 cells); the compact 7-point
    Laplacian would leave much of the divergence in place."""
    i, j, k = wp.tid()
    s = (clamped(p, i + 2, j, k) + clamped(p, i - 2, j, k) + clamped(p, i, j + 2, k)
         + clamped(p, i, j - 2, k) + clamped(p, i, j, k + 2) + clamped(p, i, j, k - 2))
    out[i, j, k] = (s - 4.0 * h2 * div[i, j, k]) / 6.0


@wp.kernel
def subtract_gradient(vel: wp.array3d(dtype=wp.vec3), p: wp.array3d(dtype=float), inv_2h: float):
    i, j, k = wp.tid()
    g = wp.vec3(clamped(p, i + 1, j, k) - clamped(p, i - 1, j, k),
                clamped(p, i, j + 1, k) - clamped(p, i, j - 1, k),
                clamped(p, i, j, k + 1) - clamped(p, i, j, k - 1))
    vel[i, j, k] = vel[i, j, k] - inv_2h * g


# ----------------------------------------------------------------------------- simulation


class SmokeSim:
    """A buoyant plume on an n^3 collocated grid (Stam's stable fluids, Fedkiw's smoke forces)."""

    def __init__(self, n: int = 64, dt: float = 0.025, jacobi_iterations: int = 10, seed: int = 7,
                 device: str = "cpu"):
        self.n, self.dt, self.iterations, self.seed, self.device = n, dt, jacobi_iterations, seed, device
        self.h = 1.0 / (n - 1)
        shape = (n, n, n)
        zeros = lambda dtype=float: wp.zeros(shape, dtype=dtype, device=device)  # noqa: E731
        self.density = zeros()  # the array the renderer reads in place
        self.temperature = zeros()
        self.velocity = zeros(wp.vec3)
        self._scalar_tmp = zeros()
        self._vector_tmp = zeros(wp.vec3)
        self._vorticity = zeros(wp.vec3)
        self._div = zeros()
        self._p = zeros()
        self._p_tmp = zeros()
        self.buoyancy, self.weight, self.confinement = 4.0, 0.4, 2.0
        self.cooling, self.fade = 0.6, 0.05  # per second
        self.step_count = 0

    @property
    def time(self) -> float:
        return self.step_count * self.dt

    def step(self) -> None:
        n, h, dt, dev = self.n, self.h, self.dt, self.device
        dim = (n, n, n)
        t = self.time
        # the source's jet turns slowly around the vertical, so the plume sways and curls
        jet = wp.vec3(0.2 * math.cos(2.5 * t), 0.6, 0.2 * math.sin(2.5 * t))
        radius = max(0.06 * (n - 1), 1.5)  # at least a few cells on coarse grids
        centre = wp.vec3(0.5 * (n - 1), max(0.1 * (n - 1), radius + 1.0), 0.5 * (n - 1))
        wp.launch(add_source, dim=dim, inputs=[self.density, self.temperature, self.velocity, centre, radius, jet,
                                                self.seed + self.step_count], device=dev)
        # velocity: self-advection, forces, projection
        wp.launch(advect_vector, dim=dim, inputs=[self.velocity, self.velocity, self._vector_tmp, dt / h], device=dev)
        self.velocity, self._vector_tmp = self._vector_tmp, self.velocity
        wp.launch(curl, dim=dim, inputs=[self.velocity, 0.5 / h, self._vorticity], device=dev)
        wp.launch(forces, dim=dim, inputs=[self.velocity, self._vorticity, self.density, self.temperature,
                                            self.buoyancy, self.weight, self.confinement, h, dt], device=dev)
        wp.launch(walls, dim=dim, inputs=[self.velocity], device=dev)
        wp.launch(divergence, dim=dim, inputs=[self.velocity, 0.5 / h, self._div], device=dev)
        for _ in range(self.iterations):  # warm-started from the last step's pressure
            wp.launch(jacobi, dim=dim, inputs=[self._p, self._div, h * h, self._p_tmp], device=dev)
            self._p, self._p_tmp = self._p_tmp, self._p
        wp.launch(subtract_gradient, dim=dim, inputs=[self.velocity, self._p, 0.5 / h], device=dev)
        wp.launch(walls, dim=dim, inputs=[self.velocity], device=dev)
        # scalars: carried by the divergence-free flow; the temperature cools, the smoke thins.
        # The density array is advected from a copy INTO itself, so the Volume's array never changes.
        wp.copy(self._scalar_tmp, self.density)
        wp.launch(advect_scalar, dim=dim, inputs=[self._scalar_tmp, self.velocity, self.density, dt / h,
                                                   math.exp(-self.fade * dt)], device=dev)
        wp.launch(advect_scalar, dim=dim, inputs=[self.temperature, self.velocity, self._scalar_tmp, dt / h,
                                                   math.exp(-self.cooling * dt)], device=dev)
        self.temperature, self._scalar_tmp = self._scalar_tmp, self.temperature
        self.step_count += 1


# ----------------------------------------------------------------------------- rendering


def smoke_transfer() -> vr.TransferFunction:
    """Thin smoke is a faint blue-grey haze, the dense core warm and opaque (values 0..1)."""
    return vr.TransferFunction(
        color_positions=[0.0, 0.15, 0.45, 0.8, 1.0],
        colors=[[0.25, 0.3, 0.45], [0.55, 0.55, 0.6], [0.95, 0.6, 0.25], [1.0, 0.35, 0.08], [1.0, 0.9, 0.6]],
        opacity_positions=[0.0, 0.03, 0.2, 0.6, 1.0],
        opacities=[0.0, 0.02, 0.1, 0.3, 0.5],
        unit_distance=1.0 / 63.0,  # opacities per 1/63 of the box whatever the grid size
    )


def camera_at(angle_deg: float) -> vr.Camera:
    a = math.radians(angle_deg)
    eye = (2.0 * math.sin(a), 0.85, 2.0 * math.cos(a))
    return vr.Camera.look_at(eye, (0.0, 0.5, 0.0), focal_length=50, horizontal_aperture=24, vertical_aperture=24,
                             clipping_range=(0.1, 100.0))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--size", type=int, default=64, help="grid nodes per axis (default 64)")
    p.add_argument("--steps", type=int, default=64, help="simulation steps (default 64)")
    p.add_argument("--every", type=int, default=4, help="render every k-th step (default 4)")
    p.add_argument("--width", type=int, default=160)
    p.add_argument("--height", type=int, default=160)
    p.add_argument("--out", default="out/insitu/smoke.####.png", help="frame pattern; #### is the frame number")
    p.add_argument("--dt", type=float, default=0.025, help="time step in seconds (default 0.025)")
    p.add_argument("--jacobi", type=int, default=10, help="pressure iterations per step (default 10)")
    p.add_argument("--orbit", type=float, default=120.0, help="camera orbit over the whole run, degrees")
    p.add_argument("--device", default="cpu", help="Warp device for simulation and rendering (cpu, cuda:0)")
    args = p.parse_args(argv)
    if args.size < 8 or args.steps < 1 or args.every < 1:
        p.error("--size must be >= 8, --steps and --every >= 1")

    sim = SmokeSim(args.size, dt=args.dt, jacobi_iterations=args.jacobi, device=args.device)
    n = args.size
    # ONE Volume over the simulation's density array for the whole run (read in place)
    volume = vr.Volume(sim.density, vr.UniformGrid(origin=(-0.5, 0.0, -0.5), spacing=(sim.h,) * 3))
    lights = (vr.AmbientLight(color=(0.75, 0.8, 1.0), intensity=0.5),
              vr.DirectionalLight(direction=(-0.4, -1.0, -0.5), color=(1.0, 0.95, 0.85), intensity=1.1))
    base = vr.Scene(volume=volume, transfer=smoke_transfer(), camera=camera_at(0.0),
                    material=vr.Material(ka=0.6, kd=0.8, ks=0.1, shininess=10.0), lights=lights)
    settings = vr.RenderSettings(width=args.width, height=args.height, sampling_distance=sim.h,
                                 device=args.device)

    print(f"smoke plume {n}^3, {args.steps} steps of {args.dt} s, a frame every {args.every} steps, "
          f"{args.width}x{args.height} on {args.device}")
    print(f"{'frame':>5} {'step':>5} {'t [s]':>6} {'sim [s]':>8} {'render [s]':>10} {'write [s]':>9}  max density")
    rows = []
    sim_seconds = 0.0
    frame = 0
    for s in range(1, args.steps + 1):
        t0 = time.perf_counter()
        sim.step()
        wp.synchronize_device(args.device)
        sim_seconds += time.perf_counter() - t0
        if s % args.every:
            continue
        frame += 1
        volume.updated()  # the density changed in place: gradients and value ranges are stale
        angle = args.orbit * s / args.steps
        t1 = time.perf_counter()
        image = vr.render(base.replace(camera=camera_at(angle)), settings)
        render_seconds = time.perf_counter() - t1
        t2 = time.perf_counter()
        path = vr.write_image(vr.expand_pattern(args.out, frame), image,
                           {"frame": frame, "scene": "examples/insitu_smoke.py", "step": s,
                            "sim_time": round(sim.time, 6)})
        write_seconds = time.perf_counter() - t2
        dmax = float(sim.density.numpy().max())
        rows.append((frame, s, sim_seconds, render_seconds, write_seconds, str(path)))
        print(f"{frame:5d} {s:5d} {sim.time:6.2f} {sim_seconds:8.3f} {render_seconds:10.3f} {write_seconds:9.3f}"
              f"  {dmax:.3f}", flush=True)
        sim_seconds = 0.0
    total_sim = sum(r[2] for r in rows) + sim_seconds
    total_render = sum(r[3] for r in rows)
    if rows:
        print(f"{len(rows)} frames ({rows[0][5]} .. {rows[-1][5]}): simulation {total_sim:.2f} s "
              f"({1000 * total_sim / args.steps:.1f} ms/step), rendering {total_render:.2f} s "
              f"({total_render / len(rows):.3f} s/frame; the first includes kernel compilation when not cached)")
    else:
        print(f"no frame rendered ({args.steps} steps, every {args.every}); simulation {total_sim:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
