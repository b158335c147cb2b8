"""A wp.Volume (NanoVDB) rendered in place (docs/formats.md, "NanoVDB"): the same image as the same data dense."""

import numpy as np
import pytest
import warp as wp

import vrwarp as vr
from vrwarp.errors import InputError

# Sparse and dense run the same arithmetic on the same float32 node values (lookups widen exactly), so the
# images agree bit for bit in practice; the bound allows a compiler's different fusing of a multiply-add in
# the lookup path (a few float32 ulps of a value <= 1, amplified by compositing: 1e-5).
SPARSE_DENSE_TOLERANCE = 1e-5
SHAPE = (20, 18, 13)  # not a multiple of the 8^3 tiles: the domain ends inside tiles


def _blob(background=0.0):
    x, y, z = np.meshgrid(*[np.linspace(-1, 1, m) for m in SHAPE], indexing="ij")
    a = np.maximum(0, 1 - (x ** 2 + y ** 2 + z ** 2) * 1.5).astype(np.float32)
    a[a < 0.05] = background
    return a


def _pair(a, background=0.0, bbox=None):
    """The same data dense and as a wp.Volume, placed alike (voxel 0.5, translated)."""
    m = np.diag([0.5, 0.5, 0.5, 1.0])
    m[:3, 3] = (1.0, 2.0, 3.0)
    dense = vr.Volume(a, world_from_grid=m)
    wv = wp.Volume.load_from_numpy(a, min_world=(1.0, 2.0, 3.0), voxel_size=0.5, bg_value=background, device="cpu")
    sparse = vr.Volume(wv, index_bbox=bbox or ((0, 0, 0), tuple(n - 1 for n in a.shape)))
    return dense, sparse


def _scene(volume, tf, camera, lit=True):
    lights = (vr.AmbientLight(intensity=0.3), vr.DirectionalLight(direction=(-1, -1, -1), intensity=1.0)) if lit else ()
    return vr.Scene(volume, tf, camera, vr.Material() if lit else vr.Material(shading=False), lights)


def _close(dense, sparse, tf, settings, lit=True):
    cam = vr.Camera.frame(dense)
    a = vr.render(_scene(dense, tf, cam, lit), settings)
    b = vr.render(_scene(sparse, tf, cam, lit), settings)
    assert np.abs(a - b).max() <= SPARSE_DENSE_TOLERANCE
    assert a[..., 3].max() > 0.1  # something was drawn
    return a, b


def test_sparse_geometry_and_kind():
    dense, sparse = _pair(_blob())
    assert sparse.sparse and sparse.shape == SHAPE and sparse.stored_type == "nanovdb"
    np.testing.assert_allclose(sparse.world_from_grid, dense.world_from_grid)
    np.testing.assert_allclose(sparse.corners_world(), dense.corners_world())


@pytest.mark.parametrize("gradient", ["paper", "analytic", "central"])
def test_sparse_renders_like_dense(gradient):
    dense, sparse = _pair(_blob())
    tf = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0))
    _close(dense, sparse, tf, vr.RenderSettings(width=40, height=32, gradient=gradient))


def test_visible_background_and_inactive_tiles_in_view():
    """A background the TF shows (0.2 > the opacity ramp's start), and tiles that are not allocated at all."""
    a = np.full((40, 24, 16), 0.2, np.float32)
    a[2:10, 3:11, 2:9] = 0.9  # one allocated block; the tiles around it are background only
    m = np.eye(4)
    dense = vr.Volume(a, world_from_grid=m)
    corners = [[x, y, z] for x in (0.0, 8.0) for y in (0.0, 8.0) for z in (0.0, 8.0)]  # the block's 8 tiles
    wv = wp.Volume.allocate_by_tiles(wp.array(np.array(corners, np.float32), dtype=wp.vec3), voxel_size=1.0,
                                     bg_value=0.2, device="cpu")
    assert wv.get_tile_count() == 8  # the domain holds 5 x 3 x 2 tiles: 22 of them are not allocated

    @wp.kernel
    def fill(v: wp.uint64, a: wp.array3d(dtype=wp.float32)):
        i, j, k = wp.tid()
        if a[i, j, k] != 0.2:
            wp.volume_store_f(v, i, j, k, a[i, j, k])

    wp.launch(fill, dim=a.shape, inputs=[wv.id, wp.array(a, dtype=wp.float32)], device="cpu")
    sparse = vr.Volume(wv, index_bbox=((0, 0, 0), (39, 23, 15)))
    tf = vr.TransferFunction(color_positions=[0.0, 1.0], colors=[[0.2, 0.4, 1.0], [1.0, 0.5, 0.1]],
                             opacity_positions=[0.1, 1.0], opacities=[0.0, 0.6])
    _close(dense, sparse, tf, vr.RenderSettings(width=40, height=32))
    # the background invisible: only the block
    tf0 = vr.TransferFunction(color_positions=[0.0, 1.0], colors=[[0.2, 0.4, 1.0], [1.0, 0.5, 0.1]],
                              opacity_positions=[0.3, 1.0], opacities=[0.0, 0.6])
    _close(dense, sparse, tf0, vr.RenderSettings(width=40, height=32), lit=False)


def test_offset_domain_nearest_and_float64():
    a = _blob()
    dense, sparse = _pair(a, bbox=((0, 0, 0), (19, 17, 12)))
    tf = vr.TransferFunction.from_colormap("magma", value_range=(0.0, 1.0))
    _close(dense, sparse, tf, vr.RenderSettings(width=32, height=28, interpolation="nearest"))
    _close(dense, sparse, tf, vr.RenderSettings(width=32, height=28, precision="float64"))


def test_default_transfer_function_matches_dense():
    from vrwarp.readers import nanovdb_volume

    a = _blob()
    dense, _ = _pair(a)
    wv = wp.Volume.load_from_numpy(a, min_world=(1.0, 2.0, 3.0), voxel_size=0.5, bg_value=0.0, device="cpu")
    sparse = nanovdb_volume(wv, index_bbox=((0, 0, 0), tuple(n - 1 for n in a.shape)))
    assert vr.scene.robust_range(sparse) == pytest.approx(vr.scene.robust_range(dense), rel=1e-6, abs=1e-9)


def test_bad_sparse_input():
    vec = wp.Volume.load_from_numpy(np.zeros((8, 8, 8, 3), np.float32), bg_value=(0.0, 0.0, 0.0), device="cpu")
    with pytest.raises(InputError, match="Vec3f"):
        vr.Volume(vec)
    _, sparse = _pair(_blob())
    with pytest.raises(InputError, match="index_bbox"):
        vr.Volume(sparse.values, index_bbox=((0, 0, 0), (0, 5, 5)))
    with pytest.raises(InputError, match="grid"):
        vr.Volume(sparse.values, vr.UniformGrid(spacing=(2, 2, 2)))
    with pytest.raises(InputError, match="value_range"):
        vr.TransferFunction.from_colormap("viridis", volume=sparse)
    tf = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0))
    cam = vr.Camera.frame(sparse)
    lit = vr.Scene(sparse, tf, cam, vr.Material(), (vr.DirectionalLight(direction=(0, 0, -1), shadows=True),))
    with pytest.raises(InputError, match="shadows"):
        vr.render(lit, vr.RenderSettings(width=8, height=8))
    with pytest.raises(InputError, match="mip"):
        vr.render(_scene(sparse, tf, cam), vr.RenderSettings(width=8, height=8, blend="mip"))


def test_read_nvdb_round_trip_and_vdb_refused(tmp_path):
    from vrwarp.readers import read_nvdb, read_volume

    a = _blob()
    dense, _ = _pair(a)
    wv = wp.Volume.load_from_numpy(a, min_world=(1.0, 2.0, 3.0), voxel_size=0.5, bg_value=0.0, device="cpu")
    wv.save_to_nvdb(str(tmp_path / "blob.nvdb"))
    bbox = ((0, 0, 0), tuple(n - 1 for n in a.shape))
    sparse = read_nvdb(tmp_path / "blob.nvdb", index_bbox=bbox)
    assert sparse.sparse and sparse.value_sample is not None and sparse.shape == a.shape
    tf = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0))
    _close(dense, sparse, tf, vr.RenderSettings(width=24, height=20))
    assert read_volume(tmp_path / "blob.nvdb").sparse  # by its name (the tiles' box: 24^3 nodes)
    (tmp_path / "x.vdb").write_bytes(b"\0")
    with pytest.raises(InputError, match="nanovdb_convert"):
        read_volume(tmp_path / "x.vdb")


def test_cli_quick_look_and_usd_openvdb_asset(tmp_path):
    from vrwarp import cli
    from vrwarp.io.frames import read_image

    a = _blob()
    wv = wp.Volume.load_from_numpy(a, voxel_size=0.5, bg_value=0.0, device="cpu")
    wv.save_to_nvdb(str(tmp_path / "blob.nvdb"))
    assert cli.main(["render", str(tmp_path / "blob.nvdb"), "--width", "24", "-o", str(tmp_path / "q.png")]) in (0, None)
    img, _ = read_image(tmp_path / "q.png")
    assert img[..., 3].max() > 0
    (tmp_path / "s.usda").write_text('''#usda 1.0
def Volume "Vol"
{
    rel field:density = </Vol/density>
    def OpenVDBAsset "density"
    {
        asset filePath = @./blob.nvdb@
    }
}
def Camera "Cam"
{
    double3 xformOp:translate = (6, 6, 30)
    uniform token[] xformOpOrder = ["xformOp:translate"]
}
''')
    with pytest.warns(UserWarning):
        scene, _ = vr.load_usd(tmp_path / "s.usda")
    assert scene.volume.sparse and scene.volume.shape == (24, 24, 16)  # its tiles' box
    np.testing.assert_allclose(scene.volume.world_from_grid[:3, :3], 0.5 * np.eye(3))


def test_sparse_brick_leaping_changes_nothing():
    """Bricks from the tile visibility: the same image and samples with and without leaping, and as dense."""
    from vrwarp.driver.levers import Levers

    a = np.zeros((64, 40, 24), np.float32)
    a[40:52, 8:26, 4:16] = _blob()[4:16, :, :12]  # a small object far inside a large empty domain
    dense, sparse = _pair(a)
    tf = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0))
    cam = vr.Camera.frame(dense)
    settings = vr.RenderSettings(width=40, height=32)
    out = {}
    for name, vol in (("dense", dense), ("sparse", sparse)):
        for leap in (True, False):
            stats = {}
            with vr.Renderer(Levers(brick_leaping=leap)) as r:
                out[name, leap] = r.render(_scene(vol, tf, cam), settings, stats=stats), stats
    assert out["sparse", True][1]["candidates"] < out["sparse", False][1]["candidates"]  # it leapt
    assert out["sparse", True][1]["samples_taken"] == out["sparse", False][1]["samples_taken"]
    np.testing.assert_array_equal(out["sparse", True][0], out["sparse", False][0])
    assert np.abs(out["sparse", True][0] - out["dense", True][0]).max() <= SPARSE_DENSE_TOLERANCE
    assert out["sparse", True][0][..., 3].max() > 0.1


@pytest.mark.parametrize("kw", [dict(compositing="preintegrated"), dict(compositing="paper"),
                                dict(compositing="preintegrated", preintegration="faces")])
def test_sparse_other_compositing_and_orthographic(kw):
    dense, sparse = _pair(_blob())
    tf = vr.TransferFunction.from_colormap("viridis", value_range=(0.0, 1.0))
    cam = vr.Camera.frame(dense, projection="orthographic")
    settings = vr.RenderSettings(width=24, height=20, **kw)
    a = vr.render(_scene(dense, tf, cam), settings)
    b = vr.render(_scene(sparse, tf, cam), settings)
    assert np.abs(a - b).max() <= SPARSE_DENSE_TOLERANCE and a[..., 3].max() > 0.1
