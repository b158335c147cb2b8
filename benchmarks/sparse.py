"""Sparse (wp.Volume in place) vs the same data dense: frame time interleaved, or peak RSS of one kind.

python benchmarks/sparse.py time N       interleaved frames, both kinds, in one process (an N^3 domain)
python benchmarks/sparse.py rss sparse|dense N    one kind only, in its own process (peak RSS = VmHWM)
"""
import sys, time, resource
import numpy as np
import warp as wp
wp.config.quiet = True
import vrwarp as vr

N = int(sys.argv[3] if sys.argv[1] == "rss" else sys.argv[2])


@wp.kernel
def fill(volume: wp.uint64, tiles: wp.array(dtype=wp.vec3i), n: float):
    t, v = wp.tid()
    o = tiles[t]
    i = o[0] + v / 64
    j = o[1] + (v / 8) % 8
    k = o[2] + v % 8
    y = float(j) / n
    cx = 0.5 + 0.15 * wp.sin(6.0 * y)
    cz = 0.5 + 0.15 * wp.cos(6.0 * y)
    r = 0.04 + 0.05 * y
    d2 = ((float(i) / n - cx) ** 2.0 + (float(k) / n - cz) ** 2.0) / (r * r)
    val = wp.max(0.0, 1.0 - d2) * (0.6 + 0.4 * wp.sin(40.0 * y + float(i) * 0.2))
    wp.volume_store_f(volume, i, j, k, val)


@wp.kernel
def densify(volume: wp.uint64, out: wp.array3d(dtype=wp.float32)):
    i, j, k = wp.tid()
    out[i, j, k] = wp.volume_lookup_f(volume, i, j, k)


def plume(n):
    ys = np.arange(0, n, 4.0)
    pts = []
    for y in ys:
        t = y / n
        cx, cz, r = 0.5 + 0.15 * np.sin(6 * t), 0.5 + 0.15 * np.cos(6 * t), 0.04 + 0.05 * t
        g = np.arange(-r, r + 1e-9, 4.0 / n)
        X, Z = np.meshgrid(g, g)
        pts.append(np.stack([(cx + X.ravel()) * n, np.full(X.size, y), (cz + Z.ravel()) * n], 1))
    pts = np.concatenate(pts).astype(np.float32)
    vol = wp.Volume.allocate_by_tiles(wp.array(pts, dtype=wp.vec3), voxel_size=1.0, bg_value=0.0, device="cpu")
    tiles = wp.empty(vol.get_tile_count(), dtype=wp.vec3i)
    vol.get_tiles(out=tiles)
    wp.launch(fill, dim=(tiles.shape[0], 512), inputs=[vol.id, tiles, float(n)])
    return vol


def scene_of(volume, cam):
    tf = vr.TransferFunction(color_positions=[0.0, 1.0], colors=[[1, 0.8, 0.6], [1, 0.3, 0.1]],
                             opacity_positions=[0.05, 1.0], opacities=[0.0, 0.6])
    return vr.Scene(volume, tf, cam, vr.Material(), (vr.AmbientLight(intensity=0.3),
                                                      vr.DirectionalLight(direction=(-1, -1, -1))))


def hwm():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM"):
            return line.split()[1] + " kB"


vol = plume(N)
box = ((0, 0, 0), (N - 1, N - 1, N - 1))
sparse = vr.Volume(vol, index_bbox=box)
cam = vr.Camera.frame(sparse, direction=(1, 0.5, 0.7))
settings = vr.RenderSettings(width=256, height=256)
r = vr.Renderer()
print(f"domain {N}^3, {vol.get_voxel_count():,} active voxels ({100 * vol.get_voxel_count() / N ** 3:.2f} %), "
      f"grid {vol.get_grid_info().size_in_bytes / 1e6:.1f} MB")
if sys.argv[1] == "rss":
    if sys.argv[2] == "dense":
        a = wp.empty((N, N, N), dtype=wp.float32)
        wp.launch(densify, dim=a.shape, inputs=[vol.id, a])
        values = a.numpy().copy()
        del a
        vol = None
        v = vr.Volume(values)
    else:
        v = sparse
    print("before render", hwm())
    for _ in range(3):
        t = time.perf_counter(); stats = {}
        r.render(scene_of(v, cam), settings, stats=stats)
        print(f"{sys.argv[2]} frame {1e3 * (time.perf_counter() - t):.0f} ms")
    print(sys.argv[2], "peak RSS", hwm(), "bytes_per_node", stats["bytes_per_node"])
else:
    a = wp.empty((N, N, N), dtype=wp.float32)
    wp.launch(densify, dim=a.shape, inputs=[vol.id, a])
    dense = vr.Volume(a.numpy().copy())
    del a
    times = {"dense": [], "sparse": []}
    imgs = {}
    for rep in range(6):
        for name, v in (("dense", dense), ("sparse", sparse)):
            t = time.perf_counter()
            imgs[name] = r.render(scene_of(v, cam), settings)
            times[name].append(1e3 * (time.perf_counter() - t))
    for name, ts in times.items():
        ts = ts[1:]  # the first frame builds the device copies
        print(f"{name}: median {np.median(ts):.0f} ms, min {min(ts):.0f} ms over {len(ts)} frames (first {times[name][0]:.0f} ms)")
    print("max |dense - sparse|", float(np.abs(imgs["dense"] - imgs["sparse"]).max()))
print(open("/proc/loadavg").read().strip())
