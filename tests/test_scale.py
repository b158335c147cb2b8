"""Scale: screen split (tiles, memory budget, threads) bit-identical to one tile, and frames on Dask.

The Dask tests run a LocalCluster of 2 worker processes on 127.0.0.1 (one thread
each), 32x24 frames, every wait bounded; the cluster and clients are closed by
fixture finalizers.
"""

import dataclasses
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from files import killed_run_temp, listing  # tests/files.py

import vrwarp as vr
from vrwarp import cli, farm
from vrwarp.studies.scenes import silicon_scene
from vrwarp.errors import InputError
from vrwarp.io.frames import read_image
from vrwarp.io.names import sidecar_name
from vrwarp.driver.plan import bytes_per_pixel, split_tiles

from test_cli import SCENE, clean_env, write_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE4 = SCENE.replace("endTimeCode = 3", "endTimeCode = 4")  # 4 frames
FRAMES = [1, 2, 3, 4]
SLOW = 4000  # samples per ray that make a 32x24 frame take about 0.3 s on one thread


@pytest.fixture(scope="module")
def silicon():
    return silicon_scene()


@pytest.fixture(scope="module")
def blob_frame(tmp_path_factory):
    path = write_scene(tmp_path_factory.mktemp("blob"), SCENE4)
    return vr.load_usd(path, 2)


# ----------------------------------------------------------------------------- screen split: API


TILES = [(1, 1), (1, 30), (40, 1), (7, 5), (16, 16), (13, 30), (40, 30), (64, 64)]
BPP = bytes_per_pixel("float32")
BPP64 = bytes_per_pixel("float64")
BUDGETS = [BPP, 3 * BPP, 39 * BPP, 40 * BPP, 41 * BPP, 10_000, "1MB"]


def _silicon_settings(**kw):
    return vr.RenderSettings(width=40, height=30, samples_per_ray=72, **kw)


@pytest.fixture(scope="module")
def silicon_reference(silicon):
    return vr.render(silicon, _silicon_settings(threads=1))


@pytest.mark.parametrize("tile", TILES, ids=lambda t: f"{t[0]}x{t[1]}")
def test_tile_size_invariance(silicon, silicon_reference, tile):
    for threads in ((3,) if tile == (1, 1) else (1, 2, 3)):  # 1200 one-pixel tiles: slow, once is enough
        image = vr.render(silicon, _silicon_settings(threads=threads, tile_size=tile))
        np.testing.assert_array_equal(image, silicon_reference, err_msg=f"tile {tile}, {threads} threads")


@pytest.mark.parametrize("budget", BUDGETS, ids=str)
def test_memory_budget_invariance(silicon, silicon_reference, budget):
    settings = _silicon_settings(threads=2, max_memory=budget)
    tiles = split_tiles(40, 30, settings, BPP)
    assert max(t.pixel_count for t in tiles) * BPP <= settings.max_memory  # the budget holds
    assert sum(t.pixel_count for t in tiles) == 40 * 30
    np.testing.assert_array_equal(vr.render(silicon, settings), silicon_reference, err_msg=f"budget {budget}")


def test_split_invariance_perspective_float64(blob_frame):
    scene, settings = blob_frame
    settings = dataclasses.replace(settings, precision="float64")
    want = vr.render(scene, dataclasses.replace(settings, threads=1))
    for kw in ({"tile_size": (5, 3)}, {"tile_size": (32, 1)}, {"max_memory": bytes_per_pixel("float64")},
               {"max_memory": 20 * bytes_per_pixel("float64")}, {"threads": 4, "tile_size": (3, 24)}):
        kw = {"threads": 2, **kw}
        np.testing.assert_array_equal(vr.render(scene, dataclasses.replace(settings, **kw)), want, err_msg=str(kw))


def test_threaded_tiles_match_serial_over_several_runs(silicon, silicon_reference):
    for run in range(4):
        for threads, tile in ((2, (8, 8)), (3, (5, 7)), (4, None), (2, None)):
            image = vr.render(silicon, _silicon_settings(threads=threads, tile_size=tile))
            np.testing.assert_array_equal(image, silicon_reference, err_msg=f"run {run}: {threads} threads, {tile}")


def _fresh(scene, settings):
    """The image with no tile state kept from earlier frames (every ray set up anew)."""
    from vrwarp.renderer import default_renderer

    default_renderer().pool.clear()
    return vr.render(scene, settings)


@pytest.mark.parametrize("threads", [1, 2])
def test_rays_kept_between_frames_only_for_the_same_view(silicon, threads):
    """Frames that keep the camera, volume geometry, size and planes reuse the last frame's rays
    (process 1 is skipped); any of them changed sets the rays up anew. Either way, the image is the
    one a fresh start renders, bit for bit."""
    base = _silicon_settings(threads=threads)
    vr.render(silicon, base)  # rays for this view are now held
    tf = silicon.transfer
    changes = [
        silicon,  # the same scene again
        silicon.replace(transfer=vr.TransferFunction(tf.color_positions, tf.colors[::-1], tf.opacity_positions,
                                                     tf.opacities * 0.5)),  # same view, other TF
        silicon.replace(lights=[vr.AmbientLight(intensity=0.5)]),  # same view, other lights
        silicon.replace(camera=vr.Camera.look_at((60.0, -40.0, 90.0), (23.5, 23.5, 23.5),
                                                 projection="perspective")),  # another view
        silicon.replace(volume=vr.Volume(np.asarray(silicon.volume.values) * 1.5,
                                         vr.UniformGrid(spacing=(1.0, 1.2, 0.9)))),  # another geometry
        silicon,  # back to the first view
    ]
    for i, scene in enumerate(changes):
        for settings in (base, dataclasses.replace(base, height=28), base):
            kept = vr.render(scene, settings)
            np.testing.assert_array_equal(kept, _fresh(scene, settings), err_msg=f"change {i}, {settings.height} rows")
            vr.render(scene, settings)  # hold this view's rays for the next render


def test_big_frames_in_bands_match_one_tile(silicon):
    """A frame whose row groups would each hold over 16 MB of state is cut into bands of adjacent rows
    (each keeping its own buffers and rays between frames): the image of one tile, bit for bit."""
    w, h = 400, 300
    settings = vr.RenderSettings(width=w, height=h, samples_per_ray=24, threads=1)
    bands = split_tiles(w, h, settings, BPP)
    assert len(bands) >= 4 and all(t.row_step == 1 for t in bands), "bands of adjacent rows, 4.5 MB each"
    assert sum(t.pixel_count for t in bands) == w * h
    want = vr.render(silicon, dataclasses.replace(settings, tile_size=(w, h)))
    for threads in (1, 2, 1):
        for frame in range(2):  # the second frame keeps each band's rays
            got = vr.render(silicon, dataclasses.replace(settings, threads=threads))
            np.testing.assert_array_equal(got, want, err_msg=f"{threads} threads, frame {frame}")


def test_frames_with_many_samples_are_cut_into_small_bands():
    """A frame whose row groups would take over SAMPLES_PER_TILE_MAX samples is cut into bands of adjacent
    rows of at most that many samples (Ctrl-C is seen between them) and at most 4.5 MB of state, so the
    threads even out over a queue of many: 1024^2 at 256 samples a ray gives 47 bands of 22 rows, not 4 of
    256 (analytic: 9 * 2^19 bytes // (1024 pixels * BPP))."""
    from vrwarp.driver.plan import _BAND_BYTES, SAMPLES_PER_TILE_MAX

    settings = vr.RenderSettings(width=1024, height=1024, samples_per_ray=256, threads=2)
    bands = split_tiles(1024, 1024, settings, BPP, planes=256)
    rows = _BAND_BYTES // (1024 * BPP)
    assert [t.row_count for t in bands[:-1]] == [rows] * (len(bands) - 1) and bands[-1].row_count <= rows
    assert all(t.row_step == 1 and t.col_count == 1024 for t in bands)
    assert sum(t.pixel_count for t in bands) == 1024 * 1024
    assert max(t.pixel_count for t in bands) * 256 <= SAMPLES_PER_TILE_MAX
    assert max(t.pixel_count for t in bands) * BPP <= _BAND_BYTES


def test_budget_too_small_for_one_pixel_api(silicon):
    with pytest.raises(InputError, match=rf"RenderSettings.max_memory: {BPP - 1} bytes cannot hold one pixel's state "
                                         rf"\({BPP} bytes\)"):
        vr.render(silicon, _silicon_settings(max_memory=BPP - 1))
    with pytest.raises(InputError, match="RenderSettings.max_memory"):
        vr.RenderSettings(max_memory="lots")
    with pytest.raises(InputError, match="RenderSettings.max_memory"):
        vr.RenderSettings(max_memory=0)
    with pytest.raises(InputError, match="RenderSettings.tile_size"):
        vr.RenderSettings(tile_size=(0, 4))
    with pytest.raises(InputError, match="RenderSettings.threads"):
        vr.RenderSettings(threads=0)


# ----------------------------------------------------------------------------- screen split: CLI


@pytest.fixture
def scene(tmp_path):
    return write_scene(tmp_path / "scene", SCENE4)


def _pixels(folder, frames=FRAMES, pattern="f.{:04d}.exr"):
    return {f: read_image(Path(folder) / pattern.format(f))[0] for f in frames}


def test_cli_split_flags_give_the_same_frames(scene, tmp_path):
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "a" / "f.####.exr"), "-q", "--threads", "1"]) == 0
    for i, flags in enumerate((["--threads", "2", "--tile-size", "7x5"], ["--tile-size", "8"],
                               ["--max-memory", "1KB", "--threads", "3"], ["--max-memory", str(BPP)])):
        out = tmp_path / f"b{i}"
        assert cli.main(["render", str(scene), "-o", str(out / "f.####.exr"), "-q", *flags]) == 0, flags
        for f, px in _pixels(out).items():
            np.testing.assert_array_equal(px, _pixels(tmp_path / "a", [f])[f], err_msg=f"{flags} frame {f}")
    _, attrs = read_image(tmp_path / "b0" / "f.0001.exr")
    assert attrs["vrwarp:settings:threads"] == 2 and attrs["vrwarp:settings:tile_size"] == "[7, 5]"


def test_cli_budget_too_small_for_one_pixel(scene, tmp_path, capsys):
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr"), "--max-memory", str(BPP - 1)]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"vrwarp: error: --max-memory: {BPP - 1} bytes cannot hold one pixel's state "
                          f"({BPP} bytes at float32)")
    assert len(err.strip().splitlines()) == 1
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr"), "--max-memory", "100",
                     "--precision", "float64"]) == 2
    assert f"({BPP64} bytes at float64)" in capsys.readouterr().err
    assert not any(tmp_path.glob("f.*"))


@pytest.mark.parametrize("flag, value", [("--max-memory", "lots"), ("--max-memory", "0"), ("--tile-size", "0x4"),
                                         ("--tile-size", "8x"), ("--threads", "0"), ("--workers", "0")])
def test_cli_bad_split_arguments_exit_2(scene, tmp_path, capsys, flag, value):
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr"), flag, value]) == 2
    assert flag in capsys.readouterr().err


def test_workers_and_scheduler_are_exclusive(scene, capsys):
    assert cli.main(["render", str(scene), "--workers", "2", "--scheduler", "tcp://127.0.0.1:1"]) == 2
    assert "not allowed with" in capsys.readouterr().err


@pytest.mark.parametrize("flag", [["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]])
def test_farm_flags_without_dask_exit_2(scene, tmp_path, capsys, monkeypatch, flag):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    assert not farm.available()
    assert cli.main(["render", str(scene), "-o", str(tmp_path / "f.####.exr"), *flag]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"vrwarp: error: {flag[0]} needs Dask distributed, which is not installed: "
                          f"pip install 'vrwarp[distributed]'"), err
    assert not any(tmp_path.glob("f.*"))


# ----------------------------------------------------------------------------- frames on Dask


def test_dask_is_imported_only_when_a_farm_runs():
    code = ("import sys, vrwarp.cli, vrwarp.farm;"
            "print([m for m in ('dask', 'distributed') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=clean_env(), timeout=60)
    assert out.stdout.strip() == "[]", out.stdout + out.stderr


def _render_serial(scene, out, extra=()):
    assert cli.main(["render", str(scene), "-o", str(Path(out) / "f.####.exr"), "-q", *extra]) == 0
    return _pixels(out)


def _run(args, timeout=120):
    return subprocess.run([sys.executable, "-m", "vrwarp", *args], capture_output=True, text=True, cwd=ROOT,
                          env=clean_env(), timeout=timeout)


def _gone(pids, timeout=20.0) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        alive = []
        for pid in pids:
            try:
                os.kill(pid, 0)
                alive.append(pid)
            except ProcessLookupError:
                pass
        if not alive:
            return True
        time.sleep(0.05)
    return False


@pytest.fixture(scope="module")
def cluster(request):
    """A LocalCluster of 2 worker processes (1 thread each) on loopback, and a client; closed at the end."""
    distributed = pytest.importorskip("distributed")
    import logging

    lc = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                                  dashboard_address=None, scheduler_kwargs=farm.QUIET_SCHEDULER,
                                  silence_logs=logging.ERROR)
    client = None

    def shut_down():
        pids = []
        if client is not None:
            try:
                pids = list(client.run(os.getpid, wait=True).values())
            finally:
                client.close(timeout=30)
        lc.close(timeout=30)
        assert lc.status.name == "closed"
        assert _gone(pids), f"worker processes {pids} outlived the cluster"

    request.addfinalizer(shut_down)
    client = distributed.Client(lc, timeout=30, set_as_default=False)
    client.wait_for_workers(2, timeout=60)
    return lc, client


@pytest.fixture
def farm_client(cluster):
    lc, client = cluster
    client.wait_for_workers(2, timeout=60)  # a worker killed by an earlier test has been restarted
    return lc, client


def test_farm_renders_the_serial_frames(farm_client, scene, tmp_path):
    lc, client = farm_client
    want = _render_serial(scene, tmp_path / "serial")
    paths = {f: tmp_path / "farm" / f"f.{f:04d}.exr" for f in FRAMES}
    results = farm.render_frames(scene, paths, scheduler=lc.scheduler_address, timeout=120)
    assert sorted(r["frame"] for r in results) == FRAMES and all(r["status"] == "rendered" for r in results)
    assert all(r["threads"] == max(1, (os.cpu_count() or 1) // 2) for r in results)  # cores // 2 worker threads
    assert all(r["scene_opens"] == 1 for r in results)  # each worker process opened the scene once
    got = _pixels(tmp_path / "farm")
    for fr in FRAMES:
        np.testing.assert_array_equal(got[fr], want[fr], err_msg=f"frame {fr}")
    _, attrs = read_image(paths[2])
    assert attrs["vrwarp:frame"] == 2 and attrs["vrwarp:scene"] == str(scene.resolve())


def test_farm_survives_a_killed_worker(farm_client, scene, tmp_path):
    lc, client = farm_client
    want = _render_serial(scene, tmp_path / "serial", ["--samples-per-ray", str(SLOW)])
    pids = client.run(os.getpid, wait=True)
    killed = {}

    def kill_a_busy_worker(result):
        if killed:
            return
        busy = [addr for addr, keys in client.processing().items()
                if any("vrwarp-" in str(k) for k in keys) and addr in pids]
        assert busy, "no worker busy with a frame"
        killed[busy[0]] = pids[busy[0]]
        os.kill(pids[busy[0]], signal.SIGKILL)

    paths = {f: tmp_path / "farm" / f"f.{f:04d}.exr" for f in FRAMES}
    job = farm.FrameJob(scene=str(scene), overrides={"samples_per_ray": SLOW, "threads": 1})
    with farm.Farm(scheduler=lc.scheduler_address) as f:
        results = f.run(job, paths, on_result=kill_a_busy_worker, timeout=120)
    assert killed
    (dead_pid,) = killed.values()
    assert sorted(r["frame"] for r in results) == FRAMES
    assert sum(r["pid"] == dead_pid for r in results) <= 1  # the frame it was rendering was re-run elsewhere
    got = _pixels(tmp_path / "farm")
    for fr in FRAMES:
        np.testing.assert_array_equal(got[fr], want[fr], err_msg=f"frame {fr}")
    assert listing(tmp_path / "farm") == [f"f.{fr:04d}.exr" for fr in FRAMES]


def test_cli_resume_and_errors_on_a_scheduler(farm_client, scene, tmp_path):
    lc, client = farm_client
    out = tmp_path / "out"
    want = _render_serial(scene, tmp_path / "serial")
    for f in (1, 3, 4):  # frames 1, 3 and 4 exist; 2 is missing and a killed run left a temp of it
        (out).mkdir(exist_ok=True)
        os.link(tmp_path / "serial" / f"f.{f:04d}.exr", out / f"f.{f:04d}.exr")
        os.link(sidecar_name(tmp_path / "serial" / f"f.{f:04d}.exr"), sidecar_name(out / f"f.{f:04d}.exr"))
    stale = killed_run_temp(out / "f.0002.exr")
    stale.write_bytes(b"half a frame")
    before = (out / "f.0001.exr").stat().st_mtime_ns
    res = _run(["render", str(scene), "-o", str(out / "f.####.exr"), "--scheduler", lc.scheduler_address,
                "--resume"])
    assert res.returncode == 0, res.stderr
    assert "1 frame rendered, 3 skipped (already complete) on the Dask cluster at" in res.stdout, res.stdout
    assert (out / "f.0001.exr").stat().st_mtime_ns == before and not stale.exists()
    for fr, px in _pixels(out).items():
        np.testing.assert_array_equal(px, want[fr])
    # an error raised on a worker (float64 state needs BPP64 bytes a pixel) comes back as exit 2, one line
    bad = write_scene(tmp_path / "bad", SCENE4.replace("int vrwarp:render:samplesPerRay = 24",
                                                       'int vrwarp:render:samplesPerRay = 24\n'
                                                       '        token vrwarp:render:precision = "float64"'))
    res = _run(["render", str(bad), "-o", str(tmp_path / "bad_out" / "f.####.exr"), "--scheduler",
                lc.scheduler_address, "--max-memory", str(BPP + 20), "-q"])
    assert res.returncode == 2, res.stderr
    assert res.stderr.strip() == (f"vrwarp: error: --max-memory: {BPP + 20} bytes cannot hold one pixel's state "
                                  f"({BPP64} bytes at float64); give at least {BPP64} bytes, e.g. --max-memory 64MB")
    assert not (tmp_path / "bad_out").exists() or not any((tmp_path / "bad_out").iterdir())


def _processes_with_env(mark: str) -> list[int]:
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid():
            try:
                if mark.encode() in (entry / "environ").read_bytes():
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def test_worker_warnings_shown_once(farm_client, tmp_path):
    lc, client = farm_client
    text = SCENE4.replace('def DomeLight "Ambient"', 'def RectLight "Panel" { }\n    def DomeLight "Ambient"')
    scene = write_scene(tmp_path / "s", text)
    res = _run(["render", str(scene), "-o", str(tmp_path / "out" / "f.####.exr"), "--scheduler",
                lc.scheduler_address, "-q"])
    assert res.returncode == 0, res.stderr
    assert res.stderr.count("vrwarp: warning: ") == 1, res.stderr
    assert "/World/Panel: RectLight lights are not supported" in res.stderr
    assert listing(tmp_path / "out") == [f"f.{f:04d}.exr" for f in FRAMES]


def test_cli_workers_2_matches_serial(scene, tmp_path):
    pytest.importorskip("distributed")
    want = _render_serial(scene, tmp_path / "serial")
    out = tmp_path / "farm"
    mark = f"VRWARP_TEST_MARK={os.getpid()}-{time.monotonic_ns()}"
    env = {**clean_env(), mark.split("=")[0]: mark.split("=")[1]}
    res = subprocess.run([sys.executable, "-m", "vrwarp", "render", str(scene), "-o", str(out / "f.####.exr"),
                          "--workers", "2"], capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    assert res.returncode == 0, res.stderr
    assert "4 frames rendered on a LocalCluster (2 workers)" in res.stdout, res.stdout
    assert f"{max(1, (os.cpu_count() or 1) // 2)} thread(s) per frame" in res.stdout, res.stdout
    assert res.stderr == "", res.stderr  # no Dask chatter
    for fr, px in _pixels(out).items():
        np.testing.assert_array_equal(px, want[fr], err_msg=f"frame {fr}")
    if Path("/proc/self/environ").exists():  # the LocalCluster's worker processes ended with the command
        deadline = time.monotonic() + 20
        while _processes_with_env(mark) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert _processes_with_env(mark) == []


def test_unreachable_scheduler_exits_2(scene, tmp_path, capsys):
    pytest.importorskip("distributed")
    t0 = time.monotonic()
    import socket

    with socket.socket() as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    from vrwarp.farm import Farm

    with pytest.raises(InputError, match=f"--scheduler tcp://127.0.0.1:{port}: cannot connect"):
        Farm(scheduler=f"tcp://127.0.0.1:{port}", connect_timeout=1)
    assert time.monotonic() - t0 < 30
