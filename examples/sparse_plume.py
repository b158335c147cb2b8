"""A sparse plume in a 1024^3 index domain: particles advected by Warp kernels, splatted into a NanoVDB
``wp.Volume`` whose memory follows the active voxels, rendered in place as an animation.

Shows: ``vrwarp.Volume(wp.Volume, index_bbox=...)`` (docs/formats.md, "NanoVDB"). Each frame the particles
(emitted at a source near the floor) rise with buoyancy through a curl-noise velocity field
(``wp.curlnoise``); a new volume is allocated from their 8^3 tiles only (``wp.Volume.allocate_by_tiles``)
and each allocated voxel sums the particles near it (a ``wp.HashGrid`` query). The domain is the whole
``--domain``^3 index box: the tiles nobody touched are never allocated, and vrwarp reads them as the
background (0), empty space the transfer function skips. Per frame it prints the active voxels, the
NanoVDB grid's bytes against a dense float32 array of the domain, and the render time.

Command: python examples/sparse_plume.py --domain 1024 --frames 1-24 --out out/plume/plume.####.png
(movie: ``ffmpeg -i out/plume/plume.%04d.png plume.mp4``).

Units: index space, one voxel = one unit (the world transform is the grid's: voxel size 1/domain, so the
domain is the unit cube); time in steps of ``--dt``.
"""

from __future__ import annotations

import argparse
from pathlib import Path
import sys
import time

import numpy as np

import vrwarp as vr

import warp as wp  # noqa: E402

wp.config.quiet = True
wp.init()

RADIUS = 3.0  # splat radius of a particle (voxels)


@wp.kernel
def advect(pos: wp.array(dtype=wp.vec3), seed: wp.uint32, t: float, dt: float, scale: float, domain: float):
    """Buoyant rise plus curl noise (divergence-free swirl), in index units; particles leaving the top stay."""
    i = wp.tid()
    p = pos[i]
    state = wp.rand_init(int(seed))
    swirl = wp.curlnoise(state, wp.vec4(p[0] * scale, p[1] * scale, p[2] * scale, t * 0.05))
    v = wp.vec3(0.0, 1.0, 0.0) * (0.004 * domain) + swirl * (0.003 * domain)
    q = p + v * dt
    q = wp.vec3(wp.clamp(q[0], 4.0, domain - 5.0), wp.min(q[1], domain - 5.0), wp.clamp(q[2], 4.0, domain - 5.0))
    pos[i] = q


@wp.kernel
def splat(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), grid: wp.uint64, pos: wp.array(dtype=wp.vec3),
          radius: float):
    """Each voxel of the allocated tiles: the sum of the particles' smooth kernels (1 - r^2/R^2)^2 near it."""
    t, v = wp.tid()
    o = tiles[t]
    i = o[0] + v / 64
    j = o[1] + (v / 8) % 8
    k = o[2] + v % 8
    x = wp.vec3(float(i), float(j), float(k))
    d = float(0.0)
    query = wp.hash_grid_query(grid, x, radius)
    index = int(0)
    while wp.hash_grid_query_next(query, index):
        r2 = wp.length_sq(pos[index] - x) / (radius * radius)
        if r2 < 1.0:
            d += (1.0 - r2) * (1.0 - r2) * 0.12
    wp.volume_store_f(volume, i, j, k, wp.min(d, 1.0))


def emit(rng, count: int, domain: int) -> np.ndarray:
    """New particles in a disc near the floor, at the domain's centre."""
    r = 0.02 * domain * np.sqrt(rng.random(count))
    a = 2 * np.pi * rng.random(count)
    c = domain / 2
    return np.stack([c + r * np.cos(a), np.full(count, 0.03 * domain) + rng.random(count) * 4, c + r * np.sin(a)],
                    axis=1).astype(np.float32)


def density_volume(positions: np.ndarray, domain: int) -> wp.Volume:
    """A NanoVDB float grid holding only the tiles the particles' splats touch (voxel size 1/domain)."""
    corners = np.array([[dx, dy, dz] for dx in (-RADIUS, RADIUS) for dy in (-RADIUS, RADIUS)
                        for dz in (-RADIUS, RADIUS)], np.float32)
    points = (positions[:, None, :] + corners[None]).reshape(-1, 3) / domain  # world = index / domain
    volume = wp.Volume.allocate_by_tiles(wp.array(points, dtype=wp.vec3), voxel_size=1.0 / domain, bg_value=0.0,
                                         device="cpu")
    n = volume.get_tile_count()
    tiles = wp.empty(n, dtype=wp.vec3i)
    volume.get_tiles(out=tiles)
    grid = wp.HashGrid(64, 64, 64)
    pos = wp.array(positions, dtype=wp.vec3)
    grid.build(pos, RADIUS)
    wp.launch(splat, dim=(n, 512), inputs=[volume.id, tiles, grid.id, pos, RADIUS])
    return volume


def frame_range(text: str) -> range:
    a, _, b = text.partition("-")
    return range(int(a), int(b or a) + 1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--domain", type=int, default=1024, help="index domain edge (voxels)")
    ap.add_argument("--frames", default="1-24", help="frame numbers, e.g. 1-24")
    ap.add_argument("--steps", type=int, default=4, help="simulation steps per frame")
    ap.add_argument("--particles", type=int, default=1500, help="particles emitted per frame")
    ap.add_argument("--dt", type=float, default=1.0)
    ap.add_argument("--width", type=int, default=320)
    ap.add_argument("--height", type=int, default=320)
    ap.add_argument("--samples-per-ray", type=int, default=None)
    ap.add_argument("--out", default="out/plume/plume.####.png",
                    help="frame file pattern (#### = the frame number), or a folder for plume.####.png in it")
    args = ap.parse_args(argv)
    if not Path(args.out).suffix or args.out.endswith("/"):
        args.out = str(Path(args.out) / "plume.####.png")
    n = args.domain
    rng = np.random.default_rng(7)
    positions = np.zeros((0, 3), np.float32)
    renderer = vr.Renderer()
    settings = vr.RenderSettings(width=args.width, height=args.height, samples_per_ray=args.samples_per_ray)
    tf = vr.TransferFunction(color_positions=[0.0, 0.3, 1.0], colors=[[0.9, 0.9, 1.0], [1.0, 0.7, 0.4],
                                                                      [1.0, 0.3, 0.1]],
                             opacity_positions=[0.02, 1.0], opacities=[0.0, 0.5])
    box = ((0, 0, 0), (n - 1, n - 1, n - 1))
    frames = frame_range(args.frames)
    for f in frames:
        t0 = time.perf_counter()
        for s in range(args.steps):
            positions = np.concatenate([positions, emit(rng, args.particles // args.steps, n)])
            pos = wp.array(positions, dtype=wp.vec3)
            wp.launch(advect, dim=len(positions), inputs=[pos, wp.uint32(3), float(f * args.steps + s), args.dt,
                                                          4.0 / n, float(n)])
            positions = pos.numpy()
        grid = density_volume(positions, n)
        volume = vr.Volume(grid, index_bbox=box)  # the whole domain; its allocated tiles hold the plume
        t1 = time.perf_counter()
        # framed on the allocated tiles' box (Volume(grid) without index_bbox), orbiting slowly
        camera = vr.Camera.frame(vr.Volume(grid), direction=(np.cos(0.05 * f), 0.35, np.sin(0.05 * f)), margin=0.3)
        scene = vr.Scene(volume, tf, camera, vr.Material(),
                         (vr.AmbientLight(intensity=0.4), vr.DirectionalLight(direction=(-0.3, -1, -0.4))))
        stats = {}
        image = renderer.render(scene, settings, stats=stats)
        t2 = time.perf_counter()
        path = args.out.replace("####", f"{f:04d}")
        vr.write_image(path, image)
        voxels = volume.values.get_voxel_count()
        grid_mb = volume.values.get_grid_info().size_in_bytes / 1e6
        print(f"frame {f}: {len(positions)} particles, {voxels:,} active voxels ({100 * voxels / n ** 3:.3g} % of "
              f"{n}^3), grid {grid_mb:.3g} MB (dense float32: {4 * n ** 3 / 1e6:.4g} MB); simulate {t1 - t0:.2f} s, "
              f"render {t2 - t1:.2f} s -> {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
