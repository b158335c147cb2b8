"""Non-uniform rectilinear grids: exact cell lookup (both methods), errors, and a real CTH run."""

import json

import numpy as np
import pytest

import vrwarp as vr
import device_helpers as dev  # tests/device_helpers.py
from vrwarp.effects import GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE

from conftest import real_data
from kernel_probes import locate_kernel

LOOKUPS = [GRID_RECTILINEAR_SEARCH, GRID_RECTILINEAR_TABLE]


def _adversarial_axes():
    rng = np.random.default_rng(17)
    widths = np.concatenate([[1e-6, 1e3, 1e-6, 1e-6, 1e3], 10.0 ** rng.uniform(-6, 3, 40)])  # 1e-6 next to 1e3
    geometric = 1.5 ** np.arange(30)
    return {
        "mixed widths": np.concatenate([[0.0], np.cumsum(widths)]),
        "geometric": np.concatenate([[0.0], np.cumsum(geometric)]) - 7.0,
        "two nodes": np.array([-2.0, 3.5]),
        "cubic stretch": 10 * (np.linspace(0, 1, 48) + 0.3 * np.linspace(0, 1, 48) ** 3) / 1.3,
    }


def _expected_cells(axis, v):
    """SPEC 2: x[i] <= v < x[i+1], the last cell also takes v == x_last."""
    return np.clip(np.searchsorted(axis, v, side="right") - 1, 0, axis.size - 2)


@pytest.mark.parametrize("precision", ["float64", "float32"])
@pytest.mark.parametrize("lookup", LOOKUPS)
@pytest.mark.parametrize("name", list(_adversarial_axes()))
def test_lookup_is_exact(name, lookup, precision, wp):
    """The cell of SPEC 2 for nodes, one ulp either side of them, the ends and random points; the
    device works on the axis and points rounded to its precision, so that is what is compared."""
    dt = np.float32 if precision == "float32" else np.float64
    axis = _adversarial_axes()[name]
    if precision == "float32" and np.any(np.diff(axis.astype(dt)) <= 0):
        pytest.skip("nodes 1e-6 apart next to 1e3-wide cells do not stay distinct in float32")
    other = np.array([0.0, 1.0, 2.5])
    rng = np.random.default_rng(3)
    ax = axis.astype(dt)
    lo, hi = ax[0], ax[-1]
    v = np.concatenate([ax, (lo + (hi - lo) * rng.random(5000)).astype(dt),  # nodes, random points
                        np.nextafter(ax[1:], dt(-np.inf)), np.nextafter(ax[:-1], dt(np.inf))])  # one ulp either side
    v = v[(v >= lo) & (v <= hi)]
    volume = vr.Volume(np.zeros((axis.size, 3, 3)), vr.RectilinearGrid(axis, other, other))
    dv = dev.device_volume(volume, precision, "cpu", need_gradients=False)
    grid = dev.grid_arg(volume, dv, precision)
    pts = np.stack([v, np.full_like(v, 1.0), np.full_like(v, 2.5)], axis=1)
    out = wp.empty(len(v), dtype=wp.vec3i)
    vec3 = wp.vec3d if precision == "float64" else wp.vec3f
    wp.launch(locate_kernel(wp.float64 if precision == "float64" else wp.float32, lookup), dim=len(v),
              inputs=[grid, wp.array(pts, dtype=vec3)], outputs=[out], device="cpu")
    cells = out.numpy()
    np.testing.assert_array_equal(cells[:, 0], _expected_cells(ax.astype(np.float64), v.astype(np.float64)),
                                  err_msg=f"{name}, {lookup}, {precision}")
    np.testing.assert_array_equal(cells[:, 2], 1, err_msg="z = 2.5 is the last node: last cell")


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_bucket_table_cost_is_bounded(precision):
    for name, axis in _adversarial_axes().items():
        if np.any(np.diff(axis.astype(np.float32 if precision == "float32" else np.float64)) <= 0):
            continue  # not a float32 axis (see test_lookup_is_exact)
        table = dev.bucket_table(axis, precision)
        assert table.base.size <= dev.BUCKETS_PER_NODE_MAX * axis.size, name
        assert 1 <= table.worst_case <= axis.size, name
    # evenly spaced or mildly stretched axes: every lookup is one comparison
    assert dev.bucket_walk_worst_case(_adversarial_axes()["cubic stretch"], precision) == 1
    assert dev.bucket_walk_worst_case(np.linspace(-3.0, 7.0, 200), precision) == 1


def _scene(grid, values, projection="perspective", world_from_grid=None):
    tf = vr.TransferFunction([0.0, 0.5, 1.0], [[0.2, 0.4, 1.0], [1.0, 0.8, 0.3], [1.0, 0.2, 0.1]],
                             [0.0, 0.3, 1.0], [0.0, 0.2, 0.7])
    cam = vr.Camera.look_at((6.0, 5.0, 9.0), (1.0, 1.0, 1.0), projection=projection,
                            horizontal_aperture=80.0 if projection == "orthographic" else 20.955,
                            vertical_aperture=80.0 if projection == "orthographic" else 15.2908)
    return vr.Scene(volume=vr.Volume(values, grid, world_from_grid=np.eye(4) if world_from_grid is None
                                     else world_from_grid),
                    transfer=tf, camera=cam, material=vr.Material(ka=0.2, kd=0.7, ks=0.3, shininess=16),
                    lights=[vr.AmbientLight(), vr.DirectionalLight(direction=(-1, -2, -1)),
                            vr.PointLight(position=(4, 5, 3), intensity=20.0)])


def test_evenly_spaced_rectilinear_equals_uniform():
    rng = np.random.default_rng(0)
    values = rng.random((6, 7, 8))
    uniform = vr.UniformGrid(origin=(0.0, 0.5, -0.5), spacing=(0.4, 0.3, 0.35))
    rect = vr.RectilinearGrid(*uniform.axes(values.shape))
    settings = vr.RenderSettings(width=20, height=16, samples_per_ray=40)
    a = vr.render(_scene(uniform, values), settings)
    for lookup in ("table", "search"):
        b = vr.render(_scene(rect, values), vr.RenderSettings(width=20, height=16, samples_per_ray=40,
                                                              cell_lookup=lookup))
        assert np.max(np.abs(a - b)) <= 1e-6, lookup


def test_both_lookups_render_the_same_image():
    rng = np.random.default_rng(1)
    x = np.cumsum(rng.uniform(0.05, 0.6, 9)) - 0.5
    y = np.cumsum(rng.uniform(0.1, 0.4, 8))
    z = np.cumsum(rng.uniform(0.02, 0.5, 10))
    values = rng.random((9, 8, 10))
    grid = vr.RectilinearGrid(x, y, z)
    imgs = [vr.render(_scene(grid, values, projection=p), vr.RenderSettings(width=24, height=18, cell_lookup=lk))
            for p in ("perspective", "orthographic") for lk in ("table", "search")]
    assert np.array_equal(imgs[0], imgs[1]) and np.array_equal(imgs[2], imgs[3])
    assert imgs[0][..., 3].max() > 0.1 and imgs[2][..., 3].max() > 0.1


@pytest.mark.parametrize("coords,match", [
    ([0.0, 1.0, 1.0, 2.0], "strictly increasing"),
    ([0.0, 2.0, 1.0], "strictly increasing"),
    ([0.0], "at least 2"),
    ([0.0, np.nan], "finite"),
])
def test_bad_coordinates_are_refused(coords, match):
    with pytest.raises(vr.InputError, match=match):
        vr.RectilinearGrid(coords, [0, 1], [0, 1])


def test_coordinate_count_must_match_the_data():
    with pytest.raises(vr.InputError, match=r"RectilinearGrid.y has 3 coordinates but the data has 4"):
        vr.Volume(np.zeros((2, 4, 2)), vr.RectilinearGrid([0, 1], [0, 1, 2], [0, 1]))


def cth_volume(name="cth_vf_armor_128x64x64_rectilinear"):
    """CTH cell data placed at the cell centres (the domain is the box of centres)."""
    path = real_data(f"{name}.npy")
    meta = json.loads(path.with_suffix(".json").read_text())
    values = np.load(path, allow_pickle=False)
    grid = vr.RectilinearGrid(*(np.asarray(meta[f"{a}_cell_centres"]) for a in "xyz"))
    return vr.Volume(values, grid)


def test_cth_shock_physics_renders():
    volume = cth_volume()
    assert volume.grid.kind is vr.GridKind.RECTILINEAR
    tf = vr.TransferFunction([0.0, 1.0], [[0.9, 0.6, 0.3], [1.0, 0.9, 0.8]], [0.0, 0.4, 1.0], [0.0, 0.3, 0.9])
    cam = vr.Camera.look_at((4.0, 9.0, 14.0), (-2.0, 0.0, 0.0))
    scene = vr.Scene(volume=volume, transfer=tf, camera=cam, material=vr.Material(ka=0.3, kd=0.7, ks=0.2),
                     lights=[vr.AmbientLight(), vr.DirectionalLight(direction=(-0.5, -1.0, -0.7))])
    img = vr.render(scene, vr.RenderSettings(width=64, height=40))
    assert np.all(np.isfinite(img))
    alpha = img[..., 3]
    # the armor plate is a slab of volume fraction 1 in part of the box: some pixels opaque, some empty
    assert alpha.max() > 0.9 and alpha.min() < 0.05
