"""vrwarp's benchmark suite, with peers in the same run (not part of the tests).

    python benchmarks/run.py [--quick] [--csv out.csv] [--peers vtk,numpy] [--scenes 1,2,3,4]
                             [--approx transfer_table=4096,shading=table]

Scenes
  1  paper     the paper's work unit: silicon 48^3, 250x250, 72 samples per ray, ambient + 1 directional
  2  lights4   scene 1 with all four light kinds (ambient, directional, point, spot)
  3  large-img scene 1 at 1024x1024, 256 samples per ray
  4  ct-256    CT head (scenes/gallery/data/headsq_ct_64x64x93_int16.npy, 3.2 x 3.2 x 1.5 mm) resampled
               trilinearly to 256^3 over the same physical box (a 256^3 synthetic field when the folder
               is absent), 512x512, 256 samples per ray, ambient + 1 directional

Every system renders in its own long-lived subprocess (so each one's peak RSS is its own);
the driver asks them for one frame at a time in turn (vrwarp, VTK, NumPy, vrwarp, ...)
so that a change in machine load hits all of them alike, and reports medians. vrwarp's
cold first frame is timed in a fresh process with an empty kernel cache (WARP_CACHE_PATH
set to a new temporary folder); the measuring process then starts with that filled cache,
which gives "process start -> first frame, warm cache". Afterwards: a pixels x samples
sweep of vrwarp (3 image sizes x 3 sample counts) with a least-squares line
ms = a + b * W*H*N.

``--approx K=V,...`` adds a second vrwarp process whose settings carry these opt-in approximations
(RenderSettings.shading / transfer_table / gradient_storage, docs/accuracy.md), interleaved with the
rest, and reports its ratio to VTK and its PSNR against the exact vrwarp frame.

Peers need ``pip install -r benchmarks/requirements.txt`` (vtk, psutil); the suite skips a peer
whose package is missing and says so.
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO))

import numpy as np  # noqa: E402

# the public CT head, where the gallery keeps its data (docs/gallery.md); else a synthetic stand-in
REAL_DATA = Path(os.environ.get("VRWARP_REAL_DATA", REPO / "scenes" / "gallery" / "data"))
CT_FILE = "headsq_ct_64x64x93_int16"

SCENES = {
    1: "paper: silicon 48^3, 250x250, 72 spr, amb+dir",
    2: "lights4: silicon 48^3, 250x250, 72 spr, amb+dir+point+spot",
    3: "large-img: silicon 48^3, 1024x1024, 256 spr, amb+dir",
    4: "ct-256: CT head 256^3, 512x512, 256 spr, amb+dir",
}
SHORT = {1: "1 paper", 2: "2 four lights", 3: "3 1024² × 256", 4: "4 CT 256³ @512²"}


# ----------------------------------------------------------------------------- scenes


def resample_linear(a: np.ndarray, n: int) -> np.ndarray:
    """Trilinear resampling of node data onto n nodes per axis spanning the same box (separable)."""
    out = np.asarray(a, dtype=np.float32)
    for ax in range(3):
        m = out.shape[ax]
        f = np.linspace(0.0, m - 1.0, n)
        i = np.clip(np.floor(f).astype(np.int64), 0, m - 2)
        u = (f - i).astype(np.float32)
        shape = [1, 1, 1]
        shape[ax] = n
        out = np.take(out, i, axis=ax) * (1 - u).reshape(shape) + np.take(out, i + 1, axis=ax) * u.reshape(shape)
    return np.ascontiguousarray(out, dtype=np.float32)


def ct_head_volume(n: int = 256):
    """(values, spacing, source): the CT head resampled to n^3, or a synthetic n^3 field."""
    npy = REAL_DATA / f"{CT_FILE}.npy"
    if npy.exists():
        meta = json.loads((REAL_DATA / f"{CT_FILE}.json").read_text())
        raw = np.load(npy, allow_pickle=False)
        extent = np.asarray(meta["spacing"], dtype=float) * (np.asarray(raw.shape) - 1)
        return resample_linear(raw, n), extent / (n - 1), f"{npy.name} resampled to {n}^3"
    # synthetic: a skull-like shell with a denser inner blob and some texture, same value scale
    x = np.linspace(-1.0, 1.0, n, dtype=np.float32)
    X, Y, Z = np.meshgrid(x, x, x * 0.7, indexing="ij")
    r = np.sqrt(X ** 2 + Y ** 2 + Z ** 2)
    field = 1050.0 * np.exp(-((r - 0.55) / 0.25) ** 2) + 1800.0 * np.exp(-((r - 0.7) / 0.04) ** 2)
    field += 80.0 * np.sin(9 * X) * np.sin(7 * Y) * np.sin(5 * Z)
    extent = np.array([201.6, 201.6, 138.0])
    return np.clip(field, 0, None).astype(np.float32), extent / (n - 1), f"synthetic {n}^3 ({REAL_DATA} absent)"


def build(sid: int, threads: int | None = None):
    """(scene, settings, description) for a benchmark scene."""
    import vrwarp as vr
    from vrwarp.studies.scenes import effect_scenes, silicon_scene

    if sid == 1:
        return silicon_scene(), vr.RenderSettings(width=250, height=250, samples_per_ray=72, threads=threads), \
            "silicon 48^3"
    if sid == 2:
        return effect_scenes()["all four"], vr.RenderSettings(width=250, height=250, samples_per_ray=72,
                                                              threads=threads), "silicon 48^3"
    if sid == 3:
        return silicon_scene(), vr.RenderSettings(width=1024, height=1024, samples_per_ray=256, threads=threads), \
            "silicon 48^3"
    if sid == 4:
        values, spacing, source = ct_head_volume(256)
        extent = spacing * (np.asarray(values.shape) - 1)
        grid = vr.UniformGrid(origin=tuple(-extent / 2), spacing=tuple(spacing))
        # raw scanner values: air ~0, soft tissue ~1000, bone > 1150
        tf = vr.TransferFunction(
            color_positions=[0, 500, 1000, 1150, 1400, 2500],
            colors=[[0, 0, 0], [0.6, 0.3, 0.2], [0.9, 0.6, 0.45], [0.95, 0.85, 0.7], [0.85, 0.82, 0.75],
                    [0.9, 0.9, 0.9]],
            opacity_positions=[0, 600, 900, 1100, 1150, 1400, 2500],
            opacities=[0, 0, 0.004, 0.008, 0.05, 0.5, 0.9])
        view = np.array([0.4, -1.0, -0.25])
        eye = 400.0 * view / np.linalg.norm(view)
        cam = vr.Camera.look_at(eye, (0, 0, 0), up=(0, 0, -1), projection="orthographic",
                                horizontal_aperture=2600.0, vertical_aperture=2600.0)
        scene = vr.Scene(volume=vr.Volume(values, grid), transfer=tf, camera=cam,
                         material=vr.Material(ka=0.3, kd=0.7, ks=0.3, shininess=20.0),
                         lights=(vr.AmbientLight(intensity=1.0),
                                 vr.DirectionalLight(direction=tuple(-view + np.array([0.3, 0.3, -0.5])),
                                                     intensity=1.0)))
        return scene, vr.RenderSettings(width=512, height=512, samples_per_ray=256, threads=threads), source
    raise SystemExit(f"unknown scene {sid}")


# ----------------------------------------------------------------------------- worker side


def _process_age() -> float:
    """Seconds since this process was created (interpreter start included)."""
    try:
        import psutil

        return time.time() - psutil.Process().create_time()
    except ImportError:
        return time.perf_counter() - _T_IMPORT


_T_IMPORT = time.perf_counter()


def parse_approx(text: str | None) -> dict:
    """``"transfer_table=4096,shading=table"`` -> RenderSettings changes (whole numbers as ints)."""
    out = {}
    for item in (text or "").split(","):
        if item.strip():
            key, _, value = item.partition("=")
            out[key.strip()] = int(value) if value.strip().isdigit() else value.strip()
    return out


def worker(system: str, sid: int, threads: int | None, once: bool, approx: str | None = None) -> int:
    # the protocol owns the real stdout; anything libraries print goes to stderr
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)

    def send(obj):
        proto.write(json.dumps(obj) + "\n")
        proto.flush()

    scene, settings, source = build(sid, threads if system.startswith("vrwarp") else None)
    info: dict = {"source": source}
    if system == "vrwarp-approx":
        import dataclasses

        settings = dataclasses.replace(settings, **parse_approx(approx))
    if system.startswith("vrwarp"):
        import vrwarp as vr
        from bench import machine

        stats: dict = {}

        def frame():
            t0 = time.perf_counter()
            img = vr.render(scene, settings, stats=stats)
            return time.perf_counter() - t0, img

        def counts():
            return {"samples_nominal": stats["samples_nominal"], "samples_taken": stats["samples_taken"],
                    "variant": stats["variant"], "planes": stats["planes"]}

        info["machine"] = machine()
    elif system == "vtk":
        from peers_vtk import VtkPeer, vtk_version

        peer = VtkPeer(scene, settings, threads=threads or 2)

        def frame():
            return peer.frame(), None

        def counts():
            W, H = settings.width, settings.height
            return {"samples_nominal": W * H * settings.samples_per_ray, "sample_distance": peer.sample_distance}

        info["vtk"] = vtk_version()
    elif system == "numpy":
        from peers_numpy import NumpySlabRenderer

        peer = NumpySlabRenderer(scene, settings)

        def frame():
            t0 = time.perf_counter()
            img = peer.render()
            return time.perf_counter() - t0, img

        def counts():
            s = peer.stats
            return {"samples_nominal": s["samples_nominal"], "samples_taken": s["samples_live"],
                    "samples_opaque": s["samples_opaque"]}

        info["numpy"] = np.__version__
    else:
        raise SystemExit(f"unknown system {system}")

    info["rss_setup_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # scene built, no frame yet
    first, img = frame()
    send({"ready": True, "first_ms": 1e3 * first, "since_start_s": _process_age(), **info})
    if once:
        return 0
    last = img
    for line in sys.stdin:
        cmd = line.split()
        if not cmd:
            continue
        if cmd[0] == "frame":
            dt, img = frame()
            last = img if img is not None else last
            send({"ms": 1e3 * dt})
        elif cmd[0] == "image":
            out = peer.image() if system == "vtk" else frame()[1]
            np.save(cmd[1], out)
            send({"saved": cmd[1]})
        elif cmd[0] == "quit":
            try:
                import psutil

                now = psutil.Process().memory_info().rss / 2 ** 20
            except ImportError:
                now = None
            send({"rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0, "rss_now_mb": now,
                  **counts()})
            return 0
    return 0


def sweep_worker(sizes, spps, frames: int) -> int:
    """vrwarp on scene 1 at sizes x samples, frames interleaved across the configurations."""
    proto = os.fdopen(os.dup(1), "w", buffering=1)
    os.dup2(2, 1)
    import vrwarp as vr
    from vrwarp.studies.scenes import silicon_scene

    scene = silicon_scene()
    configs = [(s, n) for s in sizes for n in spps]
    times = {c: [] for c in configs}
    taken = {}
    for rnd in range(frames + 1):
        for s, n in configs:
            st = vr.RenderSettings(width=s, height=s, samples_per_ray=n)
            stats: dict = {}
            t0 = time.perf_counter()
            vr.render(scene, st, stats=stats)
            if rnd:
                times[(s, n)].append(time.perf_counter() - t0)
            taken[(s, n)] = stats["samples_taken"]
    rows = [{"width": s, "height": s, "samples_per_ray": n, "whn": s * s * n, "samples_taken": taken[(s, n)],
             "median_ms": 1e3 * statistics.median(times[(s, n)]), "min_ms": 1e3 * min(times[(s, n)])}
            for s, n in configs]
    proto.write(json.dumps({"rows": rows}) + "\n")
    return 0


# ----------------------------------------------------------------------------- driver side


class Worker:
    def __init__(self, system: str, sid: int, threads: int | None, frames: int, env: dict | None = None,
                 once: bool = False, log=None, approx: str | None = None):
        self.system, self.sid, self.threads, self.frames = system, sid, threads, frames
        self.label = {"vrwarp": "vrwarp", "vrwarp-approx": "vrwarp approx", "vtk": "VTK", "numpy": "NumPy"}[system]
        if system != "numpy":
            self.label += f" {threads or os.cpu_count()}t"
        cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", system, "--scene", str(sid)]
        if threads:
            cmd += ["--threads", str(threads)]
        if once:
            cmd += ["--once"]
        if approx:
            cmd += ["--approx", approx]
        self.proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log or subprocess.DEVNULL,
                                     text=True, bufsize=1, env=dict(os.environ, **(env or {})), cwd=str(REPO))
        self.times: list[float] = []
        self.ready = self._read()
        self.final: dict = {}

    def _read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            self.proc.wait()
            raise RuntimeError(f"{self.label} worker (scene {self.sid}) died with exit code {self.proc.returncode}; "
                               f"see the worker log")
        return json.loads(line)

    def ask(self, cmd: str) -> dict:
        self.proc.stdin.write(cmd + "\n")
        self.proc.stdin.flush()
        return self._read()

    def frame(self) -> None:
        self.times.append(self.ask("frame")["ms"])

    def quit(self) -> dict:
        self.final = self.ask("quit")
        self.proc.wait(timeout=60)
        return self.final

    def close(self):
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait()


def load_str() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f}"


def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def have(module: str) -> bool:
    import importlib.util

    return importlib.util.find_spec(module) is not None


def run_scene(sid: int, args, log, tmp: Path) -> tuple[list[dict], dict]:
    frames = args.frames
    big = sid in (3, 4)
    np_frames = max(1, min(frames, args.numpy_big_frames)) if big else frames
    cache = tmp / f"warp-cache-{sid}"
    cache.mkdir()
    env = {"WARP_CACHE_PATH": str(cache)}
    extra: dict = {"load_start": load_str()}
    # 1. cold: fresh process, empty kernel cache; also fills the cache for the warm-start process
    cold = Worker("vrwarp", sid, None, 0, env=env, once=True, log=log)
    cold.proc.wait(timeout=600)
    extra["cold_first_frame_s"] = cold.ready["since_start_s"]
    extra["cold_first_render_ms"] = cold.ready["first_ms"]
    # 2. the measuring processes, started one after another (nothing else running meanwhile)
    workers = [Worker("vrwarp", sid, None, frames, env=env, log=log)]
    extra["warm_start_first_frame_s"] = workers[0].ready["since_start_s"]
    extra["warm_start_first_render_ms"] = workers[0].ready["first_ms"]
    extra["machine"] = workers[0].ready["machine"]
    extra["source"] = workers[0].ready["source"]
    try:
        if "vtk" in args.peers:
            workers.append(Worker("vtk", sid, 2, frames, log=log))
            extra["vtk_version"] = workers[-1].ready["vtk"]
        if "numpy" in args.peers:
            workers.append(Worker("numpy", sid, None, np_frames, log=log))
        if args.approx:
            workers.append(Worker("vrwarp-approx", sid, None, frames, env=env, log=log, approx=args.approx))
        if sid in args.single_thread_scenes:
            workers.append(Worker("vrwarp", sid, 1, frames, env=env, log=log))
            if "vtk" in args.peers:
                workers.append(Worker("vtk", sid, 1, frames, log=log))
        # one untimed warm-up frame each (the first frame above was also untimed), then interleaved rounds
        for w in workers:
            if w.system != "numpy":
                w.ask("frame")
        # the systems that use both cores, then the single-threaded ones, each group in interleaved rounds: on
        # this VM a core that idled through a single-threaded frame runs the next two-thread frame up to 2x
        # slower (measured: vrwarp 15 ms against 8.5 ms), which hurts the shorter frame more; the ratios
        # compare systems of one group only. Within a group the order rotates every round, so that no system
        # always follows the same one
        for group in ([w for w in workers if w.threads != 1], [w for w in workers if w.threads == 1]):
            for rnd in range(frames):
                k = rnd % max(len(group), 1)
                for w in group[k:] + group[:k]:
                    if rnd < w.frames:
                        w.frame()
        extra["load_end"] = load_str()
        # images: vrwarp vs NumPy (max abs difference), vrwarp vs VTK (mean abs RGB in [0, 1])
        imgs = {}
        for w in workers:
            if w.threads != 1 and w.system not in imgs:
                path = tmp / f"img-{sid}-{w.system}.npy"
                w.ask(f"image {path}")
                imgs[w.system] = np.load(path)
        ours = imgs["vrwarp"]
        if "vrwarp-approx" in imgs:
            mse = float(np.mean((imgs["vrwarp-approx"][..., :3].astype(np.float64) - ours[..., :3]) ** 2))
            extra["approx_psnr_db"] = float("inf") if mse == 0 else 10.0 * np.log10(1.0 / mse)
        if "numpy" in imgs:
            d = np.abs(imgs["numpy"] - ours).max(axis=2)
            extra["numpy_max_abs_diff"] = float(d.max())
            extra["numpy_pixels_over_1e-3"] = int((d > 1e-3).sum())
            extra["numpy_pixels_over_1e-4"] = int((d > 1e-4).sum())
            extra["pixels"] = int(d.size)
        if "vtk" in imgs:
            ref = np.clip(ours[..., :3], 0, 1)
            extra["vtk_mean_abs_rgb"] = float(np.abs(imgs["vtk"][..., :3] - ref).mean())
            extra["vtk_mean_abs_alpha"] = float(np.abs(imgs["vtk"][..., 3] - ours[..., 3]).mean())
            if sid == 1 or args.images:
                png = HERE / "vtk_vs_vrwarp.png" if sid == 1 else Path(args.images) / f"vtk_vs_vrwarp_{sid}.png"
                side_by_side(png, ours, imgs["vtk"])
                extra["png"] = str(png)
        for w in workers:
            w.quit()
    finally:
        for w in workers:
            w.close()
    shutil.rmtree(cache, ignore_errors=True)

    rows = []
    base = statistics.median(workers[0].times)
    for w in workers:
        med, mn = statistics.median(w.times), min(w.times)
        f = w.final
        row = {"scene_id": sid, "scene": SCENES[sid], "system": w.label, "threads": w.threads or os.cpu_count(),
               "frames": len(w.times), "median_ms": med, "min_ms": mn,
               "vrwarp_over_this": base / med,
               "samples_nominal": f.get("samples_nominal"), "samples_taken": f.get("samples_taken"),
               "nominal_per_s": f["samples_nominal"] / (med / 1e3) if f.get("samples_nominal") else None,
               "taken_per_s": f["samples_taken"] / (med / 1e3) if f.get("samples_taken") else None,
               "rss_mb": f.get("rss_mb"), "rss_end_mb": f.get("rss_now_mb"), "rss_setup_mb": w.ready["rss_setup_mb"], "first_frame_ms": w.ready["first_ms"],
               "process_start_to_first_frame_s": w.ready["since_start_s"]}
        rows.append(row)
    # same-thread-count ratio: vrwarp 1t over VTK 1t
    one = {r["system"]: r for r in rows if r["threads"] == 1}
    if "vrwarp 1t" in one and "VTK 1t" in one:
        extra["vrwarp1t_over_vtk1t"] = one["vrwarp 1t"]["median_ms"] / one["VTK 1t"]["median_ms"]
    return rows, extra


def side_by_side(path: Path, ours: np.ndarray, vtk_img: np.ndarray) -> None:
    """vrwarp | VTK | 4 x |difference|, opaque on black, through vrwarp's frame writer (sRGB PNG)."""
    from vrwarp.io.frames import write_frame

    a = np.clip(ours[..., :3], 0, 1)
    b = vtk_img[..., :3]
    gap = np.zeros((a.shape[0], 4, 3), dtype=np.float32)
    rgb = np.concatenate([a, gap, b, gap, np.clip(4 * np.abs(a - b), 0, 1)], axis=1)
    rgba = np.concatenate([rgb, np.ones(rgb.shape[:2] + (1,), dtype=np.float32)], axis=2)
    write_frame(path, rgba, metadata={"panels": "vrwarp | VTK fixed-point | 4x |difference|"}, premultiplied=False)


def fit_line(rows) -> dict:
    x = np.array([r["whn"] for r in rows], dtype=float)
    y = np.array([r["median_ms"] for r in rows], dtype=float)
    A = np.stack([np.ones_like(x), x], axis=1)
    (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
    pred = a + b * x
    r2 = 1 - ((y - pred) ** 2).sum() / ((y - y.mean()) ** 2).sum()
    k = float(np.polyfit(np.log(x), np.log(y), 1)[0])  # time ~ (W*H*N)^k
    return {"intercept_ms": float(a), "slope_ns_per_sample": float(b * 1e6), "r2": float(r2), "loglog_exponent": k,
            "max_rel_residual": float(np.max(np.abs(y - pred) / y))}


def sci(v):
    return "–" if v is None else f"{v:.2e}"


def fmt(v, nd=1):
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.{nd}f}"
    return str(v)


def print_report(rows, extras, sweep, fit, header):
    print()
    print(header)
    by = {}
    for r in rows:
        by.setdefault(r["scene_id"], {})[r["system"]] = r
    ncpu = os.cpu_count()
    print()
    print(f"| scene | vrwarp {ncpu}t ms (med / min) | VTK 2t ms | NumPy ms | vrwarp/VTK | vrwarp/NumPy "
          f"| vrwarp M samples/s nominal / taken | RSS MB peak (after setup, at end) vrwarp / VTK / NumPy |")
    print("|---|---|---|---|---|---|---|---|")
    for sid, d in by.items():
        v = d.get(f"vrwarp {ncpu}t")
        k = d.get("VTK 2t")
        n = d.get("NumPy")

        def mm(r):
            return f"{r['median_ms']:.1f} / {r['min_ms']:.1f}" if r else "–"

        def ratio(r):
            return f"{v['median_ms'] / r['median_ms']:.2f}" if r else "–"

        rss = " / ".join(f"{r['rss_mb']:.0f} ({r['rss_setup_mb']:.0f}, {fmt(r['rss_end_mb'], 0)})" if r else "–"
                         for r in (v, k, n))
        nfr = f" ({n['frames']} fr)" if n and n["frames"] != v["frames"] else ""
        print(f"| {SHORT[sid]} | {mm(v)} | {mm(k)} | {mm(n)}{nfr} | {ratio(k)} | {ratio(n)} "
              f"| {v['nominal_per_s'] / 1e6:.0f} / {v['taken_per_s'] / 1e6:.0f} | {rss} |")
    print()
    print("| scene | cold first frame s (fresh process, empty cache) | process start -> first frame s (filled cache) "
          "| NumPy vs vrwarp max abs RGBA | VTK vs vrwarp mean abs RGB | load start / end |")
    print("|---|---|---|---|---|---|")
    for sid, e in extras.items():
        print(f"| {SHORT[sid]} | {e['cold_first_frame_s']:.2f} (render call {e['cold_first_render_ms'] / 1e3:.2f}) "
              f"| {e['warm_start_first_frame_s']:.2f} (render call {e['warm_start_first_render_ms'] / 1e3:.2f}) "
              f"| {sci(e.get('numpy_max_abs_diff'))} ({e.get('numpy_pixels_over_1e-3', '–')} px > 1e-3) "
              f"| {fmt(e.get('vtk_mean_abs_rgb'), 4)} | {e['load_start']} / {e.get('load_end', '?')} |")
    approx = [(sid, d) for sid, d in by.items() if f"vrwarp approx {ncpu}t" in d]
    if approx:
        print()
        print("| scene | vrwarp approx ms (med / min) | approx / exact vrwarp | approx / VTK 2t | PSNR vs exact dB |")
        print("|---|---|---|---|---|")
        for sid, d in approx:
            a, v, k = d[f"vrwarp approx {ncpu}t"], d[f"vrwarp {ncpu}t"], d.get("VTK 2t")
            rk = f"{a['median_ms'] / k['median_ms']:.2f}" if k else "–"
            print(f"| {SHORT[sid]} | {a['median_ms']:.1f} / {a['min_ms']:.1f} | {a['median_ms'] / v['median_ms']:.3f} "
                  f"| {rk} | {fmt(extras[sid].get('approx_psnr_db'), 1)} |")
    singles = [(sid, d) for sid, d in by.items() if "vrwarp 1t" in d]
    if singles:
        print()
        print("| scene | vrwarp 1t ms (med / min) | VTK 1t ms (med / min) | vrwarp 1t / VTK 1t |")
        print("|---|---|---|---|")
        for sid, d in singles:
            v, k = d["vrwarp 1t"], d.get("VTK 1t")
            kk = f"{k['median_ms']:.1f} / {k['min_ms']:.1f}" if k else "–"
            rr = f"{v['median_ms'] / k['median_ms']:.2f}" if k else "–"
            print(f"| {SHORT[sid]} | {v['median_ms']:.1f} / {v['min_ms']:.1f} | {kk} | {rr} |")
    if sweep:
        print()
        print("linear scaling (vrwarp, scene 1 at W = H in sizes x N samples per ray):")
        print("| W×H | N | W·H·N (M) | median ms | min ms | fit ms | taken M |")
        print("|---|---|---|---|---|---|---|")
        for r in sweep:
            pred = fit["intercept_ms"] + fit["slope_ns_per_sample"] * 1e-6 * r["whn"]
            print(f"| {r['width']}² | {r['samples_per_ray']} | {r['whn'] / 1e6:.2f} | {r['median_ms']:.1f} "
                  f"| {r['min_ms']:.1f} | {pred:.1f} | {r['samples_taken'] / 1e6:.2f} |")
        print(f"fit: ms = {fit['intercept_ms']:.1f} + {fit['slope_ns_per_sample']:.2f} ns x W*H*N   "
              f"(R^2 = {fit['r2']:.4f}, max |residual| {100 * fit['max_rel_residual']:.0f}%); "
              f"log-log: ms ~ (W*H*N)^{fit['loglog_exponent']:.3f}")


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="3 frames, small sweep: to check the suite works")
    p.add_argument("--frames", type=int, help="timed warm frames per system (default 15, --quick 3)")
    p.add_argument("--csv", type=Path, help="write every measurement to this CSV file")
    p.add_argument("--peers", default="vtk,numpy", help="comma list of peers: vtk, numpy (or 'none')")
    p.add_argument("--scenes", default="1,2,3,4", help="comma list of scene ids (1-4)")
    p.add_argument("--single-thread-scenes", default="1",
                   help="scenes where vrwarp threads=1 and VTK 1 thread are also measured ('' for none)")
    p.add_argument("--numpy-big-frames", type=int, default=3, help="NumPy timed frames on scenes 3 and 4")
    p.add_argument("--no-sweep", action="store_true", help="skip the pixels x samples sweep")
    p.add_argument("--images", help="also write vtk_vs_vrwarp_<scene>.png for scenes 2-4 into this folder")
    p.add_argument("--approx", metavar="K=V,...",
                   help="also time vrwarp with these opt-in approximations, e.g. transfer_table=4096")
    p.add_argument("--worker", help=argparse.SUPPRESS)
    p.add_argument("--scene", type=int, help=argparse.SUPPRESS)
    p.add_argument("--threads", type=int, help=argparse.SUPPRESS)
    p.add_argument("--once", action="store_true", help=argparse.SUPPRESS)
    p.add_argument("--sweep-args", help=argparse.SUPPRESS)
    args = p.parse_args(argv)

    if args.worker == "sweep":
        sizes, spps, frames = json.loads(args.sweep_args)
        return sweep_worker(sizes, spps, frames)
    if args.worker:
        return worker(args.worker, args.scene, args.threads, args.once, args.approx)

    args.frames = args.frames or (3 if args.quick else 15)
    if args.quick:
        args.numpy_big_frames = 1
    args.peers = [] if args.peers in ("", "none") else [s.strip().lower() for s in args.peers.split(",")]
    for peer, module in (("vtk", "vtk"), ("numpy", "numpy")):
        if peer in args.peers and not have(module):
            print(f"peer {peer}: module {module!r} is not installed; skipped "
                  f"(pip install -r benchmarks/requirements.txt)")
            args.peers.remove(peer)
    scenes = [int(s) for s in args.scenes.split(",") if s.strip()]
    args.single_thread_scenes = {int(s) for s in args.single_thread_scenes.split(",") if s.strip()}

    tmp = Path(tempfile.mkdtemp(prefix="vrwarp-bench-"))
    log_path = tmp / "workers.log"
    rows, extras = [], {}
    t_start = time.perf_counter()
    print(f"load (1/5/15 min) at start: {load_str()}; {cpu_model()}, {os.cpu_count()} logical CPUs")
    try:
        with open(log_path, "w") as log:
            for sid in scenes:
                t0 = time.perf_counter()
                r, e = run_scene(sid, args, log, tmp)
                rows += r
                extras[sid] = e
                print(f"scene {sid} done in {time.perf_counter() - t0:.0f} s: "
                      + ", ".join(f"{x['system']} {x['median_ms']:.1f} ms" for x in r)
                      + f" (load {e['load_end']})", flush=True)
            sweep, fit = [], {}
            if not args.no_sweep:
                sizes, spps = ([128, 256], [36, 72]) if args.quick else ([128, 256, 512], [64, 128, 256])
                sf = 2 if args.quick else 5
                cmd = [sys.executable, str(Path(__file__).resolve()), "--worker", "sweep",
                       "--sweep-args", json.dumps([sizes, spps, sf])]
                out = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=log, text=True, check=True, cwd=str(REPO))
                sweep = json.loads(out.stdout.strip().splitlines()[-1])["rows"]
                fit = fit_line(sweep)
    except Exception:
        print(f"worker log: {log_path}")
        raise
    load_end = load_str()
    first = next(iter(extras.values()), {})
    versions = (f"{first.get('machine', '?')}; VTK {first.get('vtk_version', '–')}; CPU {cpu_model()}")
    header = (f"machine: {versions}\nload (1/5/15 min) at the end: {load_end}; "
              f"total {time.perf_counter() - t_start:.0f} s; {args.frames} timed frames per system "
              f"(NumPy on scenes 3-4: {args.numpy_big_frames}), interleaved")
    print_report(rows, extras, sweep, fit, header)
    if args.csv:
        records = []
        for r in rows:
            e = extras[r["scene_id"]]
            rec = dict(r, kind="frame", machine=versions, load_start=e["load_start"], load_end=e.get("load_end"))
            if r["system"].startswith("vrwarp") and r["threads"] != 1:
                rec.update(cold_first_frame_s=e["cold_first_frame_s"],
                           warm_start_first_frame_s=e["warm_start_first_frame_s"])
            if r["system"] == "NumPy":
                rec["image_diff"] = e.get("numpy_max_abs_diff")
                rec["image_diff_kind"] = "max abs RGBA vs vrwarp"
                rec["image_pixels_over_1e-3"] = e.get("numpy_pixels_over_1e-3")
            if r["system"] == "VTK 2t":
                rec["image_diff"] = e.get("vtk_mean_abs_rgb")
                rec["image_diff_kind"] = "mean abs RGB in [0,1] vs vrwarp"
            records.append(rec)
        for s in sweep:
            records.append(dict(s, kind="sweep", system="vrwarp", threads=os.cpu_count(), machine=versions,
                                fit_intercept_ms=fit["intercept_ms"], fit_slope_ns=fit["slope_ns_per_sample"],
                                fit_r2=fit["r2"], fit_loglog_exponent=fit["loglog_exponent"], load_end=load_end))
        keys: list[str] = []
        for rec in records:
            keys += [k for k in rec if k not in keys]
        with args.csv.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(records)
        print(f"\nCSV: {args.csv}")
    shutil.rmtree(tmp, ignore_errors=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
