"""scenes/gallery: every scene reads its public data from scenes/gallery/data/ and renders (24 x 24); docs/gallery.md
shows each. The tests lay the gallery out in tmp with data/ linked to the local mirror (../shared/real-data)."""

import dataclasses
import json
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import vrwarp as vr

from conftest import SHARED

ROOT = Path(__file__).resolve().parents[1]
GALLERY = ROOT / "scenes" / "gallery"
SCENES = sorted(GALLERY.glob("*.usda"))
REAL = SHARED / "real-data"

needs_data = pytest.mark.skipif(not REAL.is_dir(), reason=f"{REAL} not present")


@pytest.fixture(scope="module")
def gallery(tmp_path_factory):
    """The gallery scenes in a folder of their own, with data/ pointing at the local mirror."""
    folder = tmp_path_factory.mktemp("gallery")
    for p in SCENES:
        (folder / p.name).write_text(p.read_text())
    (folder / "data").symlink_to(REAL, target_is_directory=True)
    return folder


def data_file(path: Path) -> str:
    m = re.search(r"asset filePath = @([^@]+)@", path.read_text())
    assert m, f"{path.name}: no filePath"
    return m.group(1)


def test_gallery_has_the_scenes_the_docs_show():
    names = {p.stem for p in SCENES}
    assert {"ct_head", "neghip", "chi_combustion", "cth_armor"} <= names
    doc = (ROOT / "docs" / "gallery.md").read_text()
    for p in SCENES:
        text = p.read_text()
        assert text.startswith("#usda 1.0\n# vrwarp gallery: "), f"{p.name}: opens with a comment saying what it shows"
        assert "scenes/gallery/data/" in text.split("\n(\n", 1)[0]  # ... and where its data comes from
        rel = data_file(p)
        assert rel.startswith("data/") and "shared" not in text, rel  # never a path outside the repository
        assert f"scenes/gallery/{p.name}" in doc and f"img/gallery_{p.stem}.png" in doc
        assert (ROOT / "docs" / "img" / f"gallery_{p.stem}.png").is_file()
    assert not list((ROOT / "scenes" / "gallery").glob("*.npy"))


@needs_data
@pytest.mark.parametrize("path", SCENES, ids=[p.stem for p in SCENES])
def test_gallery_scene_renders(path, gallery):
    path = gallery / path.name
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # clean authoring: nothing ignored or defaulted
        scene, settings = vr.load_usd(path, 1)
    assert (settings.width, settings.height) == (320, 320)
    assert Path(data_file(path)).name in str((path.parent / data_file(path)).resolve())
    image = vr.render(scene, dataclasses.replace(settings, width=24, height=24))
    assert image.shape == (24, 24, 4) and np.isfinite(image).all()
    alpha = image[..., 3]
    assert alpha.max() > 0.3 and alpha[0].max() < 0.5 * alpha.max()  # something visible, not a solid wall
    assert image[..., :3].max() > 0.05


@needs_data
def test_gallery_scenes_use_the_data_as_described(gallery):
    head, _ = vr.load_usd(gallery / "ct_head.usda", 1)
    meta = json.loads((REAL / "headsq_ct_64x64x93_int16.json").read_text())
    assert head.volume.grid.spacing == tuple(meta["spacing"]) and head.volume.shape == tuple(meta["shape"])
    chi, _ = vr.load_usd(gallery / "chi_combustion.usda", 1)
    assert chi.transfer.scale == "log10"
    lo, hi = np.log10(chi.volume.values.min()), np.log10(chi.volume.values.max())
    assert hi - lo > 6 and chi.transfer.opacity_positions[0] <= lo and chi.transfer.opacity_positions[-1] >= hi
    cth, _ = vr.load_usd(gallery / "cth_armor.usda", 1)
    meta = json.loads((REAL / "cth_vf_armor_128x64x64_rectilinear.json").read_text())
    assert isinstance(cth.volume.grid, vr.RectilinearGrid)
    for axis in "xyz":  # cell data: the nodes are the cell centres
        np.testing.assert_array_equal(getattr(cth.volume.grid, axis), np.array(meta[f"{axis}_cell_centres"]))


def test_a_missing_gallery_file_says_which_command_fetches_it():
    with pytest.raises(vr.SceneFileError, match=r"public data set 'neghip_66x66x66_uint8': fetch it into the data "
                                                r"cache with .*vrwarp datasets fetch .*scenes/gallery/data"):
        if (GALLERY / "data" / "neghip_66x66x66_uint8.npy").exists():
            pytest.skip("the gallery data is present here")
        vr.load_usd(GALLERY / "neghip.usda", 1)



def test_gallery_scenes_find_fetched_data_in_the_data_cache(tmp_path, monkeypatch):
    """A data set fetched into the cache (VRWARP_DATA_DIR) is found by a gallery scene without a copy."""
    import shutil

    if not REAL.is_dir():
        pytest.skip(f"{REAL} not present")
    cache = tmp_path / "cache"
    cache.mkdir()
    for suffix in (".npy", ".json"):
        shutil.copy(REAL / f"neghip_66x66x66_uint8{suffix}", cache)
    monkeypatch.setenv("VRWARP_DATA_DIR", str(cache))
    scene_file = tmp_path / "neghip.usda"
    scene_file.write_text((GALLERY / "neghip.usda").read_text())  # data/ is absent beside this copy
    scene, _ = vr.load_usd(scene_file, 1)
    assert scene.volume.shape == (66, 66, 66)
