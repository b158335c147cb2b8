"""vrwarp.animation: time series from files / 4-D arrays / callables (each read once) and render_animation."""

import io
import os
import sys

import numpy as np
import pytest
from files import listing  # tests/files.py

import vrwarp as vr
from vrwarp.io import readers
from vrwarp.animation import AnimationResult, TimeSeries, render_animation
from vrwarp.io.frames import read_image, write_frame


def field(t: float, n=(8, 7, 6)) -> np.ndarray:
    """A blob that moves with t (float32, values 0..1)."""
    x, y, z = np.meshgrid(*(np.linspace(-1, 1, m) for m in n), indexing="ij")
    return np.exp(-3.0 * ((x - 0.4 * np.sin(t)) ** 2 + y ** 2 + (z - 0.3 * t) ** 2)).astype(np.float32)


def write_vtk(path, values, spacing=(0.5, 0.5, 0.5)):
    """A VTK legacy ASCII STRUCTURED_POINTS file (x fastest)."""
    nx, ny, nz = values.shape
    flat = " ".join(f"{v:.6g}" for v in values.transpose(2, 1, 0).reshape(-1))
    path.write_text("# vtk DataFile Version 3.0\nt\nASCII\nDATASET STRUCTURED_POINTS\n"
                    f"DIMENSIONS {nx} {ny} {nz}\nORIGIN 0 0 0\nSPACING {spacing[0]} {spacing[1]} {spacing[2]}\n"
                    f"POINT_DATA {nx * ny * nz}\nSCALARS d float 1\nLOOKUP_TABLE default\n{flat}\n")
    return path


@pytest.fixture
def count_np_load(monkeypatch):
    calls = []
    real = np.load

    def counting(*args, **kw):
        calls.append(str(args[0]))
        return real(*args, **kw)

    monkeypatch.setattr(np, "load", counting)
    return calls


# ----------------------------------------------------------------------------- sources


def test_files_each_read_once_and_held_frames_share_the_volume(tmp_path, count_np_load):
    a, b = tmp_path / "a.npy", tmp_path / "b.npy"
    np.save(a, field(0.0))
    np.save(b, field(1.0))
    grid = vr.UniformGrid(origin=(1, 2, 3), spacing=(0.5, 0.5, 0.25))
    series = TimeSeries([a, a, b, a], grid=grid, start=1)
    assert series.frames == [1, 2, 3, 4] and len(series) == 4
    count_np_load.clear()
    v1, v2, v3, v4 = (series[f] for f in (1, 2, 3, 4))
    assert series.reads == 2 and len(count_np_load) == 2  # a and b, once each
    assert v1 is v2 is v4 and v3 is not v1  # same object: the renderer keeps its device copy
    np.testing.assert_array_equal(v3.values, field(1.0))
    assert v1.grid == grid
    for _ in range(3):  # a second pass reads nothing
        list(series)
    assert series.reads == 2 and len(count_np_load) == 2
    assert series.path(3) == b


def test_file_changed_on_disk_is_read_again(tmp_path):
    a = tmp_path / "a.npy"
    np.save(a, field(0.0))
    series = TimeSeries([a])
    first = series[0]
    np.save(a, field(0.5, n=(9, 7, 6)))  # new content, new size
    second = series[0]
    assert series.reads == 2 and second is not first and second.shape == (9, 7, 6)


def test_reader_formats_go_through_read_volume(tmp_path, monkeypatch):
    calls = []
    real = readers.read_volume

    def counting(path, *args, **kw):
        calls.append(os.path.basename(path))
        return real(path, *args, **kw)

    monkeypatch.setattr(readers, "read_volume", counting)
    files = [write_vtk(tmp_path / f"f{i}.vtk", field(float(i))) for i in range(3)]
    world = np.eye(4)
    world[:3, 3] = (10, 0, 0)
    series = TimeSeries([files[0], files[1], files[1], files[2]], world_from_grid=world)
    vols = list(series)
    assert calls == ["f0.vtk", "f1.vtk", "f2.vtk"] and series.reads == 3
    assert vols[1] is vols[2]
    assert vols[0].grid.spacing == (0.5, 0.5, 0.5)  # the file's own grid
    np.testing.assert_allclose(vols[3].values, field(2.0), atol=1e-6)
    np.testing.assert_array_equal(vols[0].world_from_grid, world)


def test_4d_array_and_4d_npy(tmp_path, count_np_load):
    data = np.stack([field(t) for t in (0.0, 0.5, 1.0)])
    series = TimeSeries(data, grid=vr.UniformGrid(spacing=(2, 2, 2)))
    assert series.frames == [0, 1, 2]
    v = [series[i] for i in (2, 0, 2, 1, 0)]
    assert series.reads == 3 and v[0] is v[2] and v[1] is v[4]
    np.testing.assert_array_equal(v[3].values, data[1])
    path = tmp_path / "series.npy"
    np.save(path, data)
    count_np_load.clear()
    mm = TimeSeries(path, start=5)
    assert len(count_np_load) == 1  # opened once (memory-mapped)
    assert mm.frames == [5, 6, 7]
    np.testing.assert_array_equal(mm[7].values, data[2])
    mm[7], mm[7]
    assert mm.reads == 1 and len(count_np_load) == 1


def test_callable_called_once_per_frame(wp):
    calls = []

    def values(frame):
        calls.append(frame)
        if frame == 3:  # a Warp array is rendered in place
            return wp.array(field(3.0), dtype=wp.float32, device="cpu")
        return field(float(frame))

    series = TimeSeries(values, frames=range(1, 4), grid=vr.UniformGrid(spacing=(0.5, 0.5, 0.5)))
    vols = [series[f] for f in (1, 2, 1, 3, 2, 3)]
    assert calls == [1, 2, 3] and series.reads == 3
    assert vols[0] is vols[2] and vols[3] is vols[5]
    assert type(vols[3].values).__module__.startswith("warp")
    assert series.frames == [1, 2, 3]
    with pytest.raises(vr.InputError, match="not one of"):
        series[4]
    # a callable may return whole Volumes; without frames= any integer frame works
    free = TimeSeries(lambda f: vr.Volume(field(f), vr.UniformGrid(origin=(f, 0, 0))))
    assert free[-7].grid.origin == (-7.0, 0.0, 0.0)
    with pytest.raises(vr.InputError, match="no frame list"):
        len(free)


def test_cache_size_evicts_least_recently_used():
    calls = []
    series = TimeSeries(lambda f: calls.append(f) or field(float(f)), frames=range(4), cache_size=2)
    for f in (0, 1, 0, 2, 0, 1):
        series[f]
    assert calls == [0, 1, 2, 1]  # 1 was evicted by 2; 0 stayed (recently used)


def test_bad_sources_and_frames(tmp_path):
    with pytest.raises(vr.InputError, match="4-D"):
        TimeSeries(np.zeros((4, 4, 4)))
    with pytest.raises(vr.InputError, match="empty"):
        TimeSeries([])
    np.save(tmp_path / "v.npy", field(0.0))
    with pytest.raises(vr.InputError, match="4-D"):
        TimeSeries(tmp_path / "v.npy")  # one 3-D file is not a series
    series = TimeSeries([tmp_path / "v.npy", tmp_path / "missing.npy"])
    with pytest.raises(vr.InputError, match="outside the series"):
        series[2]
    with pytest.raises(vr.InputError, match="missing.npy"):
        series[1]
    with pytest.raises(vr.InputError, match="frames= "):
        TimeSeries(np.zeros((2, 3, 3, 3)), frames=[0, 1])
    bad = TimeSeries(lambda f: np.full((3, 3, 3), np.nan), frames=[0])
    with pytest.raises(vr.InputError, match="frame 0.*non-finite"):
        bad[0]


# ----------------------------------------------------------------------------- render_animation


def scene_with(volume, frame=0):
    tf = vr.TransferFunction([0.0, 0.5, 1.0], [[0.1, 0.2, 0.8], [0.9, 0.6, 0.2], [1, 1, 1]], [0.0, 1.0], [0.0, 0.6])
    cam = vr.Camera.look_at((3.0 * np.sin(0.3 * frame), 1.0, 3.0 * np.cos(0.3 * frame)), (1.75, 1.5, 1.25),
                            clipping_range=(0.1, 100))
    return vr.Scene(volume=volume, transfer=tf, camera=cam,
                    lights=[vr.AmbientLight(intensity=0.4), vr.DirectionalLight(direction=(-1, -1, -1))])


SETTINGS = vr.RenderSettings(width=16, height=12, samples_per_ray=12)


def test_render_animation_writes_frames_identical_to_hand_rendering(tmp_path):
    data = np.stack([field(t) for t in (0.0, 0.7, 1.4)])
    series = TimeSeries(data, grid=vr.UniformGrid(spacing=(0.5, 0.5, 0.5)), start=1)
    base = scene_with(series[1])

    def scene_for_frame(f):
        return series.scene_for(base)(f).replace(camera=scene_with(series[f], f).camera)

    result = render_animation(scene_for_frame, series.frames, SETTINGS, tmp_path / "anim" / "a.####.exr",
                              metadata={"run": "test"})
    assert isinstance(result, AnimationResult)
    paths, times = result
    assert [p.name for p in paths] == ["a.0001.exr", "a.0002.exr", "a.0003.exr"]
    assert len(times) == 3 and all(t > 0 for t in times)
    assert listing(tmp_path / "anim") == ["a.0001.exr", "a.0002.exr", "a.0003.exr"]  # no temporaries
    for f, path in zip(series.frames, paths):
        by_hand = vr.render(scene_with(vr.Volume(data[f - 1], vr.UniformGrid(spacing=(0.5,) * 3)), f), SETTINGS)
        ref = write_frame(tmp_path / f"hand.{f}.exr", by_hand)
        got, attrs = read_image(path)
        np.testing.assert_array_equal(got, read_image(ref)[0])
        np.testing.assert_allclose(got.astype(np.float32), by_hand, atol=2e-3)
        assert attrs["vrwarp:frame"] == f and attrs["vrwarp:run"] == "test"
    assert series.reads == 3
    a, b = (read_image(p)[0] for p in paths[:2])
    assert not np.array_equal(a, b)


def test_render_animation_png_pattern_and_progress_bar(tmp_path, monkeypatch):
    vol = vr.Volume(field(0.0), vr.UniformGrid(spacing=(0.5, 0.5, 0.5)))

    class Tty(io.StringIO):
        def isatty(self):
            return True

    err = Tty()
    monkeypatch.setattr(sys, "stderr", err)
    paths, _ = render_animation(lambda f: scene_with(vol, f), [4, 9], SETTINGS, str(tmp_path / "p_%03d.png"),
                                metadata=lambda f: {"note": f"frame{f}"})
    assert [p.name for p in paths] == ["p_004.png", "p_009.png"]
    assert "2/2" in err.getvalue() and "frame" in err.getvalue()
    img, attrs = read_image(paths[1])
    assert img.shape == (12, 16, 4) and img[..., 3].max() > 0
    assert attrs["vrwarp:note"] == "frame9"
    # without a terminal (or with progress=False) nothing is printed
    quiet = Tty()
    monkeypatch.setattr(sys, "stderr", quiet)
    render_animation(lambda f: scene_with(vol, f), [1], SETTINGS, tmp_path / "q.png", progress=False)
    assert quiet.getvalue() == "" and (tmp_path / "q.0001.png").is_file()


def test_render_animation_errors(tmp_path):
    with pytest.raises(vr.InputError, match="callable"):
        render_animation("nope", [1], SETTINGS, tmp_path / "x.png")
    with pytest.raises(vr.InputError, match="returned int"):
        render_animation(lambda f: 3, [1], SETTINGS, tmp_path / "x.png", progress=False)
    assert not list(tmp_path.iterdir())
