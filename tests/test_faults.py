"""Fault injection: full disks, short writes, truncated frames, two runs in one folder, FIFOs, a
scheduler that never answers, bad bytes, overflowing vectors, runaway frame lists, Ctrl-C.

Every case checks the exit status, that the message names the file or flag, that nothing corrupt
sits under a final name and that no temporary file is left behind. All on loopback or in tmp.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from files import listing  # tests/files.py
from test_cli import SCENE, clean_env, run, write_scene

import vrwarp as vr
import vrwarp.readers  # noqa: F401 (vr.readers)
from vrwarp import jobs
from vrwarp.errors import InputError, RenderError, SceneFileError
from vrwarp.io import frames as frames_io
from vrwarp.io.frames import frame_complete, read_image, write_frame
from vrwarp.io.names import TEMP_MARK

FORMATS = ("png", "jpg", "exr", "tif")


def _no_temps(folder: Path) -> bool:
    return not any(TEMP_MARK in n for n in os.listdir(folder))


def _image(w=300, h=300):
    return np.random.default_rng(3).random((h, w, 4)).astype(np.float32)


# ----------------------------------------------------------------------------- full disk, short writes


@pytest.fixture
def tiny_disk(tmp_path):
    """A 150 kB tmpfs (root only; skipped where mounting is not allowed)."""
    mnt = tmp_path / "tiny"
    mnt.mkdir()
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    res = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=150k", "tmpfs", str(mnt)], capture_output=True)
    if res.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {res.stderr.decode(errors='replace').strip()}")
    yield mnt
    subprocess.run(["umount", "-l", str(mnt)], capture_output=True)


@pytest.mark.parametrize("ext", FORMATS)
def test_full_disk_never_leaves_a_corrupt_frame(tiny_disk, ext):
    """Writing until the disk is full: each frame is either complete and verified, or absent;
    a JPEG encoder error on a full disk cannot end the process (it encodes into memory)."""
    written, failed = [], []
    for i in range(6):
        path = tiny_disk / f"f.{i:04d}.{ext}"
        try:
            write_frame(path, _image(), {"frame": i})
            written.append(path)
        except RenderError as exc:
            assert str(path) in str(exc) and "write failed" in str(exc)
            failed.append(path)
    assert failed, "the 150 kB disk never filled up"
    for path in written:
        assert frame_complete(path, 300, 300), path
    for path in failed:
        assert not path.exists(), path
    assert _no_temps(tiny_disk)


def test_cli_on_a_full_disk_exits_1_with_the_file_named(tiny_disk, tmp_path):
    scene = write_scene(tmp_path / "scene", SCENE.replace("endTimeCode = 3", "endTimeCode = 40"))
    res = run(["render", str(scene), "--width", "400", "-o", str(tiny_disk / "f.####.png"), "-q"])
    assert res.returncode == 1, res.stderr
    assert "write failed" in res.stderr and str(tiny_disk) in res.stderr
    assert listing(tiny_disk), "no frame fitted at all"
    for name in listing(tiny_disk):
        assert frame_complete(tiny_disk / name, 400, 300), name
    assert _no_temps(tiny_disk)


@pytest.mark.parametrize("ext", FORMATS)
def test_short_write_is_caught(tmp_path, monkeypatch, ext):
    """A writer that silently writes half the bytes (what a lying filesystem does) is caught by the
    read-back: RenderError, no final file, no temporary."""
    real = frames_io._write_all
    monkeypatch.setattr(frames_io, "_write_all", lambda fd, data: real(fd, data[: len(data) // 2]))
    path = tmp_path / f"f.{ext}"
    with pytest.raises(RenderError, match="write failed"):
        write_frame(path, _image(40, 30))
    assert not path.exists() and listing(tmp_path) == []


def test_corrupted_bytes_on_disk_are_caught(tmp_path, monkeypatch):
    """The bytes read back differ from those written (a flipped byte): refused before the rename."""
    real = frames_io._write_all

    def flip(fd, data):
        data = bytearray(data)
        data[len(data) // 2] ^= 0xFF
        return real(fd, bytes(data))

    monkeypatch.setattr(frames_io, "_write_all", flip)
    with pytest.raises(RenderError, match="differ"):
        write_frame(tmp_path / "f.exr", _image(40, 30))
    assert listing(tmp_path) == []


@pytest.mark.parametrize("ext", FORMATS)
def test_resume_rerenders_a_truncated_frame(tmp_path, ext):
    scene = write_scene(tmp_path / "scene")
    out = tmp_path / "out"
    assert run(["render", str(scene), "-o", str(out / f"f.####.{ext}"), "-q"]).returncode == 0
    victim = out / f"f.0002.{ext}"
    good, _ = read_image(victim)
    victim.write_bytes(victim.read_bytes()[:-1])  # one byte short: most decoders still accept it
    assert not frame_complete(victim, 32, 24)
    res = run(["render", str(scene), "-o", str(out / f"f.####.{ext}"), "--resume"])
    assert res.returncode == 0 and "1 frame rendered, 2 skipped" in res.stdout, res.stdout + res.stderr
    assert frame_complete(victim, 32, 24) and np.array_equal(read_image(victim)[0], good)


def test_resume_does_not_trust_a_frame_without_its_check(tmp_path):
    scene = write_scene(tmp_path / "scene")
    out = tmp_path / "out"
    out.mkdir()
    write_frame(out / "other.exr", _image(32, 24))
    os.replace(out / "other.exr", out / "f.0001.exr")  # a file of the right size, not written for this name
    res = run(["render", str(scene), "-o", str(out / "f.####.exr"), "--resume", "-q"])
    assert res.returncode == 0 and all(frame_complete(out / f"f.{i:04d}.exr", 32, 24) for i in (1, 2, 3))


# ----------------------------------------------------------------------------- two runs, one folder


def test_two_renders_into_one_folder_do_not_collide(tmp_path):
    scene = write_scene(tmp_path / "scene", SCENE.replace("endTimeCode = 3", "endTimeCode = 8"))
    out = tmp_path / "out"
    for trial in range(3):
        args = [sys.executable, "-m", "vrwarp", "render", str(scene), "-o", str(out / "f.####.exr"), "-q",
                "--threads", "1"]
        procs = [subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=clean_env())
                 for _ in range(2)]
        results = [p.communicate(timeout=300) for p in procs]
        for p, (_, err) in zip(procs, results):
            assert p.returncode == 0, f"trial {trial}: {err}"
        assert all(frame_complete(out / f"f.{i:04d}.exr", 32, 24) for i in range(1, 9)), trial
        assert _no_temps(out), trial


def test_live_temp_files_of_another_run_are_left_alone(tmp_path):
    target = tmp_path / "f.0002.exr"
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        from vrwarp.io.names import temp_name

        mine = temp_name(target)
        theirs = mine.with_name(mine.name.replace(f"-{os.getpid()}.", f"-{other.pid}."))
        theirs.write_bytes(b"another live run's frame in progress")
        jobs.remove_stale_temps(target)
        assert theirs.exists()
        write_frame(target, _image(8, 6))
        assert theirs.exists() and frame_complete(target, 8, 6)
    finally:
        other.kill()
        other.wait()


# ----------------------------------------------------------------------------- things that would block


def test_fifo_as_root_layer_or_sublayer_is_refused(tmp_path):
    scene = write_scene(tmp_path / "scene")
    fifo = tmp_path / "scene" / "fifo.usda"
    os.mkfifo(fifo)
    res = run(["info", str(fifo)])
    assert res.returncode == 2 and "not a regular file" in res.stderr and "fifo.usda" in res.stderr
    with_sub = scene.with_name("sub.usda")
    with_sub.write_text(SCENE.replace("#usda 1.0\n(", "#usda 1.0\n(\n    subLayers = [@./fifo.usda@]", 1))
    res = run(["render", str(with_sub), "-o", str(tmp_path / "o" / "f.####.exr")])
    assert res.returncode == 2 and "fifo.usda (used by" in res.stderr, res.stderr
    assert not (tmp_path / "o").exists() or listing(tmp_path / "o") == []


def test_missing_sublayer_is_reported_in_our_words(tmp_path):
    scene = write_scene(tmp_path / "scene", SCENE.replace("#usda 1.0\n(", "#usda 1.0\n(\n    subLayers = "
                                                                              "[@./gone.usda@]", 1))
    res = run(["info", str(scene)])
    assert res.returncode == 0
    assert "warning: " in res.stderr and "gone.usda" in res.stderr and "not found" in res.stderr
    assert "Could not load sublayer" not in res.stderr  # USD's own line is replaced by ours


class _Server:
    """A loopback socket that accepts and then never answers (``junk``: answers garbage once)."""

    def __init__(self, junk: bool = False):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.junk, self.conns = junk, []
        threading.Thread(target=self._serve, daemon=True).start()

    def _serve(self):
        while True:
            try:
                c, _ = self.sock.accept()
            except OSError:
                return
            self.conns.append(c)
            if self.junk:
                c.sendall(b"\xff" * 4096)

    def close(self):
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("junk", [False, True])
def test_scheduler_that_never_answers_exits_2(tmp_path, junk):
    pytest.importorskip("distributed")
    scene = write_scene(tmp_path / "scene")
    server = _Server(junk)
    try:
        res = subprocess.run([sys.executable, "-m", "vrwarp", "render", str(scene), "-o",
                              str(tmp_path / "o" / "f.####.exr"), "--scheduler", f"tcp://127.0.0.1:{server.port}",
                              "--timeout", "3"], capture_output=True, text=True, env=clean_env(), timeout=120)
    finally:
        server.close()
    assert res.returncode == 2, res.stderr
    assert f"--scheduler tcp://127.0.0.1:{server.port}" in res.stderr
    assert len(res.stderr.strip().splitlines()) == 1, res.stderr  # one line, no traceback


@pytest.mark.parametrize("address", ["notanaddress", "tcp://host", "tcp://127.0.0.1:99999", "http://x:1"])
def test_bad_scheduler_addresses_exit_2_before_anything(tmp_path, address):
    scene = write_scene(tmp_path / "scene")
    res = run(["render", str(scene), "-o", str(tmp_path / "o" / "f.####.exr"), "--scheduler", address])
    assert res.returncode == 2 and "--scheduler" in res.stderr and "expected a Dask scheduler address" in res.stderr
    assert not (tmp_path / "o").exists()


# ----------------------------------------------------------------------------- bad bytes, bad numbers


def test_non_utf8_usda_exits_2_naming_the_line(tmp_path):
    scene = write_scene(tmp_path / "scene")
    scene.write_bytes(scene.read_bytes() + b"# caf\xe9\n")
    res = run(["info", str(scene)])
    assert res.returncode == 2 and "not UTF-8" in res.stderr and "blob.usda: line" in res.stderr, res.stderr


def test_unwritable_output_exits_2_before_rendering(tmp_path):
    scene = write_scene(tmp_path / "scene")
    blocker = tmp_path / "file"
    blocker.write_text("a file where a folder should be")
    res = run(["render", str(scene), "-o", str(blocker / "f.####.exr")])
    assert res.returncode == 2 and "cannot write into" in res.stderr and str(blocker) in res.stderr, res.stderr
    if os.geteuid() != 0:  # root writes anywhere; a read-only folder only stops others
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        assert run(["render", str(scene), "-o", str(ro / "f.####.exr")]).returncode == 2


def test_accuracy_out_file_and_nan_target_exit_2(tmp_path):
    f = tmp_path / "a-file"
    f.write_text("x")
    res = run(["accuracy", "--builtin", "marschner-lobb", "--quick", "--out", str(f)])
    assert res.returncode == 2 and "--out" in res.stderr
    res = run(["accuracy", "--builtin", "marschner-lobb", "--quick", "--target-psnr", "nan"])
    assert res.returncode == 2 and "finite" in res.stderr


def test_vectors_whose_square_overflows_are_normalized():
    assert vr.DirectionalLight(direction=(1e300, 1e300, 0)).direction == pytest.approx((2 ** -0.5, 2 ** -0.5, 0))
    assert vr.SpotLight(axis=(0, 0, -1e-320)).axis == (0.0, 0.0, -1.0)
    with pytest.raises(InputError, match="non-zero"):
        vr.DirectionalLight(direction=(0, 0, 0))


def test_usd_light_under_a_huge_scale_keeps_its_direction(tmp_path):
    text = SCENE.replace('float3 xformOp:rotateXYZ = (-30, 20, 0)\n        uniform token[] xformOpOrder = '
                         '["xformOp:rotateXYZ"]', 'double3 xformOp:scale = (1e200, 1e200, 1e200)\n        uniform '
                         'token[] xformOpOrder = ["xformOp:scale"]')
    scene, _ = vr.load_usd(write_scene(tmp_path / "s", text), 1)
    (key,) = [l for l in scene.lights if isinstance(l, vr.DirectionalLight)]
    assert key.direction == pytest.approx((0.0, 0.0, -1.0))


# ----------------------------------------------------------------------------- runaway frame lists


def test_runaway_frame_lists_are_refused_without_building_them(tmp_path):
    with pytest.raises(InputError, match="at most 1,000,000"):
        jobs.parse_frames("1-100000000000")
    scene = write_scene(tmp_path / "scene", SCENE.replace("endTimeCode = 3", "endTimeCode = 100000000"))
    res = run(["info", str(scene)])
    assert res.returncode == 0 and "1-100000000 (100000000 frames" in res.stdout
    res = run(["render", str(scene), "-o", str(tmp_path / "o" / "f.####.exr")])
    assert res.returncode == 2 and "--frames" in res.stderr


def test_load_usd_refuses_frames_outside_the_range_and_non_integers(tmp_path):
    path = write_scene(tmp_path / "scene")
    with pytest.raises(InputError, match="outside the scene's frame range 1-3"):
        vr.load_usd(path, 7)
    with pytest.raises(InputError, match="integer"):
        vr.load_usd(path, 1.5)
    bad = write_scene(tmp_path / "nan", SCENE.replace("timeCodesPerSecond = 24", "timeCodesPerSecond = nan"))
    with pytest.raises(SceneFileError, match="timeCodesPerSecond"):
        vr.load_usd(bad)


# ----------------------------------------------------------------------------- Ctrl-C


def test_long_rays_are_split_so_an_interrupt_is_seen_between_tiles():
    from vrwarp.driver.plan import SAMPLES_PER_TILE_MAX, split_tiles

    settings = vr.RenderSettings(width=64, height=48, threads=2)
    tiles = split_tiles(64, 48, settings, 144, planes=10_000_000)
    assert len(tiles) > 2
    assert max(t.pixel_count for t in tiles) * 10_000_000 <= max(SAMPLES_PER_TILE_MAX, 10_000_000)
    assert sorted((t.row_start + t.row_step * i, t.col_start + c) for t in tiles for i in range(t.row_count)
                  for c in range(t.col_count)) == [(r, c) for r in range(48) for c in range(64)]


def test_ctrl_c_ends_a_long_frame_between_tiles(tmp_path):
    scene = write_scene(tmp_path / "scene")
    proc = subprocess.Popen([sys.executable, "-m", "vrwarp", "render", str(scene), "--frames", "1",
                             "--samples-per-ray", "3000000", "-o", str(tmp_path / "o" / "f.####.exr"), "-q"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=clean_env())
    time.sleep(8)  # started, kernels loaded, tiles in flight (the whole frame takes minutes)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130 and "interrupted" in err, err
    assert not (tmp_path / "o").exists() or listing(tmp_path / "o") == []


# ----------------------------------------------------------------------------- readers: FIFOs, bombs, lies

def _limited(code: str, address_space_bytes: int = 2**30) -> subprocess.CompletedProcess:
    """Python ``code`` in a child under an address-space limit (a reader that allocates what a
    small file promises would die of MemoryError there)."""
    prelude = ("import resource, sys; resource.setrlimit(resource.RLIMIT_AS, "
               f"({address_space_bytes}, {address_space_bytes}));\n")
    return subprocess.run([sys.executable, "-c", prelude + code], capture_output=True, text=True, timeout=120,
                          env=clean_env())


@pytest.mark.parametrize("suffix", [".npy", ".cube", ".json", ".vtk"])
def test_fifo_data_files_are_refused_not_waited_on(tmp_path, suffix):
    fifo = tmp_path / f"data{suffix}"
    os.mkfifo(fifo)
    call = f"r.read_array({str(fifo)!r}, 'npy')" if suffix == ".npy" else f"r.read_volume({str(fifo)!r})"
    code = f"import vrwarp.readers as r\ntry:\n    {call}\nexcept Exception as e:\n    print(type(e).__name__, e)\n"
    res = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, env=clean_env())
    assert "SceneFileError" in res.stdout and "not a regular file" in res.stdout and str(fifo) in res.stdout, res


def test_dev_zero_as_a_data_file_is_refused():
    for fmt in ("cube", "vtk"):
        with pytest.raises(SceneFileError, match="not a regular file"):
            vr.readers.read_volume("/dev/zero", fmt)


def test_gzip_bomb_is_refused_under_a_memory_limit(tmp_path):
    import gzip

    bomb = tmp_path / "bomb.cube.gz"
    with gzip.open(bomb, "wb", compresslevel=1) as f:
        f.write(b"comment\ncomment\n    1    0.0 0.0 0.0\n 1000 0.1 0 0\n 1000 0 0.1 0\n 1000 0 0 0.1\n 1 0 0 0 0\n")
        chunk = b"0.0 " * 2**18
        for _ in range(2**10):  # 1 GiB of text inflated (the limit: a GiB of address space), MBs on disk
            f.write(chunk)
    assert bomb.stat().st_size < 20 * 2**20
    res = _limited(f"import vrwarp.readers as r\ntry:\n    r.read_cube({str(bomb)!r})\n"
                   "except Exception as e:\n    print(type(e).__name__, e)\n")
    assert "SceneFileError" in res.stdout and "bomb.cube.gz" in res.stdout, res.stdout + res.stderr
    assert "MemoryError" not in res.stdout + res.stderr


def test_npz_bomb_and_lying_npz_headers_are_refused(tmp_path):
    import zipfile

    bomb = tmp_path / "bomb.npz"
    with zipfile.ZipFile(bomb, "w", compression=zipfile.ZIP_DEFLATED, compresslevel=1) as z:
        with z.open("density.npy", "w", force_zip64=True) as f:
            np.lib.format.write_array_header_1_0(f, {"descr": "<f4", "fortran_order": False,
                                                     "shape": (512, 512, 1024)})
            zero = bytes(2**24)
            for _ in range(64):  # 1 GiB of zeros
                f.write(zero)
    assert bomb.stat().st_size < 20 * 2**20
    code = (f"import vrwarp.readers as r\ntry:\n    r.read_array({str(bomb)!r}, 'npz')\n"
            "except Exception as e:\n    print(type(e).__name__, e)\n")
    res = _limited(code)
    assert "SceneFileError" in res.stdout and "bomb.npz" in res.stdout, res.stdout + res.stderr
    assert "MemoryError" not in res.stdout + res.stderr
    liar = tmp_path / "liar.npz"
    with zipfile.ZipFile(liar, "w", compression=zipfile.ZIP_DEFLATED) as z:
        with z.open("density.npy", "w") as f:
            np.lib.format.write_array_header_1_0(f, {"descr": "<f8", "fortran_order": False,
                                                     "shape": (2**40, 2**20, 8)})
            f.write(bytes(64))
    res = _limited(code.replace(str(bomb), str(liar)))
    assert "SceneFileError" in res.stdout and "liar.npz" in res.stdout, res.stdout + res.stderr
    assert "MemoryError" not in res.stdout + res.stderr


def test_vtk_dimensions_whose_product_overflows_are_refused(tmp_path):
    path = tmp_path / "big.vtk"
    path.write_text("# vtk DataFile Version 3.0\nbig\nASCII\nDATASET STRUCTURED_POINTS\n"
                    "DIMENSIONS 4294967296 4294967296 4\nORIGIN 0 0 0\nSPACING 1 1 1\n"
                    "POINT_DATA 0\nSCALARS d float 1\nLOOKUP_TABLE default\n0 0 0\n")
    with pytest.raises(SceneFileError, match="big.vtk"):
        vr.readers.read_vtk(path)
