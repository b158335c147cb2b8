"""Frame files (process 5): EXR round trips, sRGB encoded exactly once, alpha, metadata, atomic writes, names."""

import os
import subprocess
import sys

import numpy as np
import pytest
from files import listing  # tests/files.py

from vrwarp.errors import InputError
from vrwarp.io.colour import srgb_decode, srgb_encode
from vrwarp.io.frames import image_size, read_image, read_linear, write_frame
from vrwarp.io.names import expand_pattern, format_of, stale_temps, temp_name

META = {"frame": 7, "scene": "/scenes/x.usda", "render_time": 0.125, "fps": 24.0,
        "settings": {"width": 6, "precision": "float32", "samples_per_ray": 72}}


def sample_image():
    rng = np.random.default_rng(1)
    img = rng.uniform(0, 1, (5, 6, 4)).astype(np.float32)
    img[..., :3] *= img[..., 3:4]  # premultiplied
    img[0, 0] = (0.5, 0.5, 0.5, 1.0)
    img[0, 1] = (0.0, 0.0, 0.0, 0.0)
    img[0, 2] = (0.25, 0.0, 0.1, 0.5)
    img[0, 3] = (3.0, 0.0, 0.0, 1.0)  # HDR, clipped in 8-bit files only
    return img


def test_exr_float_round_trip_is_exact(tmp_path):
    img = sample_image()
    p = write_frame(tmp_path / "a.exr", img, META, exr_pixel_type="float")
    px, attrs = read_image(p)
    assert px.dtype == np.float32
    np.testing.assert_array_equal(px, img)


def test_exr_half_is_the_default_and_within_half_precision(tmp_path):
    img = sample_image()
    px, attrs = read_image(write_frame(tmp_path / "a.exr", img, META))
    assert px.dtype == np.float16
    np.testing.assert_array_equal(px, img.astype(np.float16))  # round to nearest half, nothing else
    np.testing.assert_allclose(px.astype(np.float32), img, rtol=2 ** -11, atol=2 ** -24)
    assert attrs["compression"] == "zip"
    assert px[0, 3, 0] == 3.0  # linear and unclipped


def test_exr_metadata_is_typed(tmp_path):
    _, attrs = read_image(write_frame(tmp_path / "a.exr", sample_image(), META))
    assert attrs["Software"].startswith("vrwarp ")
    assert attrs["vrwarp:frame"] == 7 and isinstance(attrs["vrwarp:frame"], int)
    assert attrs["vrwarp:render_time"] == pytest.approx(0.125)
    assert attrs["vrwarp:scene"] == "/scenes/x.usda"
    assert attrs["vrwarp:settings:samples_per_ray"] == 72
    assert attrs["vrwarp:settings:precision"] == "float32"
    assert attrs["FramesPerSecond"] == (24, 1)
    assert '"frame": 7' in attrs["ImageDescription"]


def test_png_is_srgb_encoded_exactly_once(tmp_path):
    img = sample_image()
    px, attrs = read_image(write_frame(tmp_path / "a.png", img, META))
    assert px.dtype == np.uint8 and px.shape == (5, 6, 4)
    # linear 0.5 -> sRGB 0.7354 -> 188 (not 128: unencoded; not 225: encoded twice)
    np.testing.assert_array_equal(px[0, 0], [188, 188, 188, 255])
    assert px[0, 3, 0] == 255  # clipped
    np.testing.assert_array_equal(px[0, 1], [0, 0, 0, 0])


def test_png_alpha_is_unpremultiplied_once(tmp_path):
    img = sample_image()
    px, _ = read_image(write_frame(tmp_path / "a.png", img, META))
    # (0.25, 0, 0.1) at alpha 0.5 is straight (0.5, 0, 0.2)
    want = np.floor(srgb_encode([0.5, 0.0, 0.2]) * 255 + 0.5)
    np.testing.assert_array_equal(px[0, 2, :3], want)
    assert px[0, 2, 3] == 128
    straight = np.divide(img[..., :3], img[..., 3:4], out=np.zeros_like(img[..., :3]), where=img[..., 3:4] > 0)
    expect = np.floor(srgb_encode(straight) * 255 + 0.5)
    np.testing.assert_array_equal(px[..., :3], expect)


def test_png_metadata_as_strings(tmp_path):
    _, attrs = read_image(write_frame(tmp_path / "a.png", sample_image(), META))
    assert attrs["Software"].startswith("vrwarp ")
    assert attrs["vrwarp:frame"] == "7" and attrs["vrwarp:scene"] == "/scenes/x.usda"
    assert '"render_time": 0.125' in attrs["ImageDescription"]


def test_jpeg_has_no_alpha_and_is_the_image_over_black(tmp_path):
    img = np.zeros((16, 16, 4), np.float32)
    img[...] = (0.25, 0.25, 0.25, 0.5)  # premultiplied: over black it is linear 0.25 -> sRGB 137
    px, attrs = read_image(write_frame(tmp_path / "a.jpg", img, META))
    assert px.shape == (16, 16, 3)
    assert np.all(np.abs(px.astype(int) - 137) <= 1)  # lossy, but flat
    assert attrs["Software"].startswith("vrwarp ")
    assert '"frame": 7' in attrs["ImageDescription"]


def test_tiff_is_16_bit_srgb_unassociated(tmp_path):
    img = sample_image()
    px, attrs = read_image(write_frame(tmp_path / "a.tif", img, META))
    assert px.dtype == np.uint16
    assert px[0, 0, 0] == np.floor(srgb_encode(0.5) * 65535 + 0.5)
    assert px[0, 2, 3] == 32768
    assert attrs["Software"].startswith("vrwarp ")


def test_background_images_are_not_unpremultiplied_and_are_opaque(tmp_path):
    img = np.full((2, 2, 4), 0.5, np.float32)  # RGB already over a grey background
    px, _ = read_image(write_frame(tmp_path / "a.png", img, premultiplied=False))
    assert px[0, 0, 0] == 188 and px[0, 0, 3] == 255  # the background colour is kept: an opaque picture
    px, _ = read_image(write_frame(tmp_path / "b.png", img, premultiplied=False, opaque=False))
    assert px[0, 0, 0] == 188 and px[0, 0, 3] == 128  # asked for: the render's alpha kept
    px, _ = read_image(write_frame(tmp_path / "c.tif", sample_image(), opaque=True))
    assert px.dtype == np.uint16 and np.all(px[..., 3] == 65535)  # over black, opaque


def test_png_of_a_render_over_a_white_background_is_white_and_opaque(tmp_path):
    """Issue 16, friction 9: background=(1, 1, 1) + PNG stored background pixels as (0, 0, 0, 0)."""
    import vrwarp as vr

    values = np.zeros((4, 4, 4))
    values[1:3, 1:3, 1:3] = 1.0
    volume = vr.Volume(values, vr.UniformGrid(origin=(0, 0, 0), spacing=(1, 1, 1)))
    settings = vr.RenderSettings(width=24, height=24, samples_per_ray=16, background=(1.0, 1.0, 1.0))
    image = vr.render(vr.default_scene(volume, direction=(1, 0.3, 0.2)), settings)
    px, _ = read_image(vr.write_image(tmp_path / "w.png", image, premultiplied=False))
    assert tuple(px[0, 0]) == (255, 255, 255, 255) and np.all(px[..., 3] == 255)


def test_read_linear_inverts_the_8bit_encoding(tmp_path):
    img = sample_image()
    img[0, 3] = (1.0, 0.0, 0.0, 1.0)
    back = read_linear(write_frame(tmp_path / "a.png", img))
    np.testing.assert_allclose(back, img, atol=0.01)


def test_writes_are_atomic(tmp_path, monkeypatch):
    target = tmp_path / "f.0001.exr"
    write_frame(target, sample_image())
    before = target.read_bytes()
    import OpenImageIO as oiio

    real_create = oiio.ImageOutput.create

    class Failing:
        def __init__(self, out):
            self.out = out

        def open(self, *a):
            return self.out.open(*a)

        def write_image(self, *a):
            raise KeyboardInterrupt  # interrupted in the middle of the write

        def close(self):
            return self.out.close()

        def geterror(self):
            return ""

    monkeypatch.setattr(oiio.ImageOutput, "create", staticmethod(lambda name: Failing(real_create(name))))
    with pytest.raises(KeyboardInterrupt):
        write_frame(target, np.zeros((5, 6, 4), np.float32))
    monkeypatch.undo()
    assert target.read_bytes() == before  # the old complete frame, untouched
    assert listing(tmp_path) == ["f.0001.exr"]  # no temporary left behind


def test_temp_names_and_stale_temps(tmp_path):
    target = tmp_path / "f.0002.png"
    tmp = temp_name(target)
    assert tmp.parent == target.parent and tmp.suffix == ".png" and tmp.name.startswith(".f.0002.png")
    assert f"-{os.getpid()}." in tmp.name  # the writer's host and pid are in the name
    tmp.write_bytes(b"half a frame")
    assert stale_temps(target) == []  # this live process's own temporary file is not stale
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    gone = tmp.with_name(tmp.name.replace(f"-{os.getpid()}.", f"-{int(dead.stdout)}."))
    gone.write_bytes(b"left by a killed run")
    other_host = tmp.with_name(tmp.name.replace("partial-", "partial-elsewhere-host-x"))
    other_host.write_bytes(b"another machine's")
    assert stale_temps(target) == [gone]  # only a temporary whose writer has ended on this host
    assert image_size(target) is None
    write_frame(target, sample_image())
    assert image_size(target) == (6, 5)


def test_bad_inputs():
    with pytest.raises(InputError, match="extension"):
        format_of("x.bmp")
    with pytest.raises(InputError, match="one of"):
        format_of("x.exr", "gif")
    with pytest.raises(InputError, match=r"\(H, W, 4\)"):
        write_frame("/tmp/never.exr", np.zeros((4, 4, 3)))


@pytest.mark.parametrize("pattern, frame, name", [
    ("out/s.####.exr", 7, "out/s.0007.exr"),
    ("out/s.%04d.png", 12, "out/s.0012.png"),
    ("s_##.exr", 3, "s_03.exr"),
    ("s.%d.exr", 3, "s.3.exr"),
    ("silicon.exr", 48, "silicon.0048.exr"),
    ("out/frame", 5, "out/frame.0005"),
    ("a.####.b.exr", 10000, "a.10000.b.exr"),
])
def test_expand_pattern(pattern, frame, name):
    assert expand_pattern(pattern, frame) == name


def test_srgb_round_trip():
    x = np.linspace(0, 1, 1001)
    np.testing.assert_allclose(srgb_decode(srgb_encode(x)), x, atol=1e-12)
    assert srgb_encode(0.5) == pytest.approx(0.735357, abs=1e-6)


def test_pictures_show_themselves_in_notebooks(tmp_path):
    """``vr.show`` / ``Picture._repr_png_``: the PNG a notebook displays is the frame, sRGB-encoded once."""
    import vrwarp as vr

    img = sample_image()
    pic = vr.show(img)  # no notebook here: returns the Picture
    assert isinstance(pic, vr.Picture) and repr(pic) == "<vrwarp.Picture 6x5>"
    png = pic._repr_png_()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    (tmp_path / "nb.png").write_bytes(png)
    shown, _ = read_image(tmp_path / "nb.png")
    saved, _ = read_image(pic.save(tmp_path / "saved.png"))
    np.testing.assert_array_equal(shown, saved)
    np.testing.assert_array_equal(np.asarray(pic), img)
