"""The gallery's data sets: a registry (files, SHA-256, source, licence) and a checked download.

Four real volumes from VTKData (``pyvista/vtk-data`` on GitHub, BSD-3), each converted to a
``NAME.npy`` array with a ``NAME.json`` sidecar (source, spacing or coordinates, units), and the
silicon density that ships inside the package (``fetch("silicon")`` returns the packaged file, with
no download). The converted ``.npy`` files are not published anywhere upstream, so they are fetched
from a mirror of these exact files: its base URL comes from ``VRWARP_DATA_URL`` (the project hosts
no default mirror yet, so fetching needs it). Files land in ``VRWARP_DATA_DIR``, by default the
user cache (``platformdirs.user_cache_dir("vrwarp")``, which is ``pooch.os_cache("vrwarp")``).
Every file is checked against its SHA-256 by pooch before it takes its final name; a file that does
not match is refused (:class:`~vrwarp.errors.InputError`) and nothing is left under that name.

Importing this module downloads nothing and loads neither pooch nor requests::

    from vrwarp import datasets
    datasets.names()                          # the registered data sets
    datasets.fetch("neghip_66x66x66_uint8")   # Path of the .npy (the .json is fetched beside it)

``VRWARP_DATA_DIR=scenes/gallery/data vrwarp datasets fetch all`` puts the files where the gallery
scenes read them (docs/gallery.md).
"""

from __future__ import annotations

import difflib
import logging
import os
from pathlib import Path
from types import MappingProxyType

from .errors import InputError

__all__ = ["names", "info", "path", "fetch", "fetch_files", "fetch_all", "data_dir", "base_url", "DATA_DIR_ENV", "DATA_URL_ENV"]

DATA_DIR_ENV = "VRWARP_DATA_DIR"
DATA_URL_ENV = "VRWARP_DATA_URL"
DEFAULT_BASE_URL = None  # no public mirror of the converted files yet: VRWARP_DATA_URL is required
PACKAGED_DIR = Path(__file__).resolve().parent / "data"

VTKDATA_COMMIT = "126ee906165a8b2f984f08259a4a2d32cf3b3409"
VTKDATA_TREE = f"https://github.com/pyvista/vtk-data/tree/{VTKDATA_COMMIT}/Data/"
VTKDATA_LICENCE = ("BSD-3-Clause (VTKData Copyright.txt: Copyright (c) 1993-2008 Ken Martin, Will Schroeder, "
                   "Bill Lorensen; keep the notice, LICENSES/VTKData-Copyright.txt, with the data)")
VTKDATA_NOTICE = ("LICENSES/VTKData-Copyright.txt", "7876dec881e6909f76c47d631cfd0b9daed66e520a77d3ad016a6b9a490b9420",
                  1768)


def _entry(description, source, licence, files, packaged=False):
    """One registry entry; ``files`` are (name, sha256, bytes), the ``.npy`` first."""
    return MappingProxyType({
        "description": description, "source": source, "licence": licence, "packaged": packaged,
        "files": tuple(f[0] for f in files),
        "sha256": MappingProxyType({f[0]: f[1] for f in files}),
        "bytes": MappingProxyType({f[0]: f[2] for f in files}),
    })


REGISTRY = MappingProxyType({
    "headsq_ct_64x64x93_int16": _entry(
        "CT head (VTK 'headsq' quarter resolution), int16, uniform 3.2 x 3.2 x 1.5 mm",
        VTKDATA_TREE + "headsq (quarter.1..93 + quarter.nhdr)", VTKDATA_LICENCE,
        (("headsq_ct_64x64x93_int16.npy", "60946e7e98d5c3566827c93019ef19b7f9dc03891dd2ea9ccd782a88cbba14dd", 761984),
         ("headsq_ct_64x64x93_int16.json", "58219bc88342c794dacc2fb6e14b1dc07a0dddef091049557ec5cd935acd22ca", 1663),
         VTKDATA_NOTICE)),
    "neghip_66x66x66_uint8": _entry(
        "neghip: negative potential of a high-potential iron protein (VolVis), uint8, uniform",
        VTKDATA_TREE + "neghip.slc", VTKDATA_LICENCE,
        (("neghip_66x66x66_uint8.npy", "669ac70a8b55f821891722ea8ccd55c5aced8c4b304850d129ac8e851dbbc829", 287624),
         ("neghip_66x66x66_uint8.json", "cf3f4de718c1a7b744dd8a85653e45de64632187388b17ea7c048d7900d1767c", 1584),
         VTKDATA_NOTICE)),
    "chi_combustion_50x50x50_float32": _entry(
        "Sandia 'chi' combustion brick (SAND2011-4648), float32, uniform; render log10",
        VTKDATA_TREE + "chi_field/chi_chunk_0_700_0_50x50x50.bov", VTKDATA_LICENCE,
        (("chi_combustion_50x50x50_float32.npy", "aa4d633f85cac1832516bdadae1981678e769d8d202090064770cc7ccd392dcb",
          500128),
         ("chi_combustion_50x50x50_float32.json", "2e743af6ddaf137e03839187da302d39111b33a3ff7a35b057796bfacb464974",
          2020),
         VTKDATA_NOTICE)),
    "cth_vf_armor_128x64x64_rectilinear": _entry(
        "CTH shock physics: armor-plate volume fraction, float32 cell data, non-uniform rectilinear",
        VTKDATA_TREE + "cth.vtr ('Volume Fraction for Armor Plate')", VTKDATA_LICENCE,
        (("cth_vf_armor_128x64x64_rectilinear.npy", "f45b151606a8e885f4d62e1d336bf4d9f602ff8f705eba5969682aeb9cdec075",
          2097280),
         ("cth_vf_armor_128x64x64_rectilinear.json",
          "ba551229400c723f5f868236635a5d74034e8f81f644053b4ae7c2b261c91578", 11128),
         VTKDATA_NOTICE)),
    "silicon": _entry(
        "Si valence electron density, Quantum ESPRESSO, cubic cell at 48^3 (ships with vrwarp)",
        "Debian quantum-espresso-data 6.7-2, PP/examples/example01/reference/sicharge (vrwarp/data/)",
        "GPL-2 (Quantum ESPRESSO; vrwarp/data/LICENSES/)",
        (("si_qe_density_cubic48.npy", "48b199fb5d67965e5ad3b9c06cb51711fc9dc18829be4872aa8f8142af811afc", 442496),
         ("si_qe_density_cubic48.json", "7cee965c145433c77d3bcaa61be955271ba409e7a6ee35a82470e7d62abbf4cd", 4349)),
        packaged=True),
})


def names() -> list[str]:
    """The registered data sets, in registry order (``silicon`` ships with the package)."""
    return list(REGISTRY)


def _entry_of(name: str):
    if not isinstance(name, str) or name not in REGISTRY:
        close = difflib.get_close_matches(str(name), list(REGISTRY), n=3, cutoff=0.6)
        stems = {n.split("_")[0]: n for n in REGISTRY}  # "neghp" is close to "neghip", not to its long name
        close += [stems[s] for s in difflib.get_close_matches(str(name).split("_")[0], list(stems), n=3, cutoff=0.6)
                  if stems[s] not in close]
        hint = f"; did you mean {' or '.join(close)}?" if close else f"; known: {', '.join(REGISTRY)}"
        raise InputError(f"unknown data set {name!r}{hint}", field="name")
    return REGISTRY[name]


def info(name: str) -> dict:
    """What the registry says about a data set: files, sha256, bytes, source, licence, description, packaged."""
    e = _entry_of(name)
    return {"name": name, "files": list(e["files"]), "sha256": dict(e["sha256"]), "bytes": dict(e["bytes"]),
            "source": e["source"], "licence": e["licence"], "description": e["description"],
            "packaged": e["packaged"]}


def data_dir() -> Path:
    """Where fetched files go: ``VRWARP_DATA_DIR``, else the user cache (``pooch.os_cache("vrwarp")``)."""
    env = os.environ.get(DATA_DIR_ENV, "").strip()
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("vrwarp"))


def base_url() -> str | None:
    """The mirror's base URL: ``VRWARP_DATA_URL``, else the default mirror (none yet), ending in ``/``."""
    url = os.environ.get(DATA_URL_ENV, "").strip() or DEFAULT_BASE_URL
    if not url:
        return None
    return url if url.endswith("/") else url + "/"


def path(name: str) -> Path | None:
    """The local ``.npy`` of a data set if it (and its sidecar) is present, else None (nothing is fetched)."""
    e = _entry_of(name)
    folder = PACKAGED_DIR if e["packaged"] else data_dir()
    if all((folder / f).is_file() for f in e["files"][:2]):  # the .npy and its .json (not the licence notice)
        return folder / e["files"][0]
    return None


def _no_mirror(name: str, e) -> InputError:
    return InputError(
        f"cannot fetch data set {name!r}: set {DATA_URL_ENV} to the base URL of a mirror of these files "
        f"({', '.join(e['files'])}); vrwarp's .npy files are conversions, not published upstream. "
        f"Original source: {e['source']}; licence: {e['licence']}", field=DATA_URL_ENV)


def _fetch_files(name: str, e, url: str, folder: Path) -> list[Path]:
    import pooch
    import requests

    registry = {f: f"sha256:{e['sha256'][f]}" for f in e["files"]}
    store = pooch.create(path=folder, base_url=url, registry=registry, retry_if_failed=0)
    logger = pooch.get_logger()
    level = logger.level
    logger.setLevel(logging.WARNING)  # pooch says "Downloading ..." at INFO; the CLI prints where files went
    out = []
    try:
        for f in e["files"]:
            try:
                out.append(Path(store.fetch(f)))
            except ValueError as exc:  # pooch: the download's SHA-256 does not match the registry
                raise InputError(f"data set {name!r}: the download of {f} from {url}{f} does not match its "
                                 f"registered SHA-256 and was refused (nothing kept under {folder / f}): {exc}",
                                 field="sha256") from None
            except requests.exceptions.RequestException as exc:
                raise InputError(f"data set {name!r}: cannot download {f} from {url}{f} ({exc}); check "
                                 f"{DATA_URL_ENV} (a mirror of these files). Original source: {e['source']}",
                                 field=DATA_URL_ENV) from None
            except OSError as exc:
                raise InputError(f"data set {name!r}: cannot write {folder / f} ({exc}); check {DATA_DIR_ENV}",
                                 field=DATA_DIR_ENV) from None
    finally:
        logger.setLevel(level)
    return out


def fetch_files(name: str) -> list[Path]:
    """Every file of a data set, fetched and checked if not already here; their local paths (``.npy`` first).

    A file already in the folder with the registered SHA-256 is not downloaded again.
    """
    e = _entry_of(name)
    if e["packaged"]:
        return [PACKAGED_DIR / f for f in e["files"]]
    url = base_url()
    if url is None:
        raise _no_mirror(name, e)
    return _fetch_files(name, e, url, data_dir())


def fetch(name: str) -> Path:
    """The local ``.npy`` of a data set, downloaded (with its ``.json``) and checked if needed."""
    return fetch_files(name)[0]


def fetch_all() -> dict[str, Path]:
    """Fetch every registered data set; ``{name: .npy path}``."""
    return {n: fetch(n) for n in REGISTRY}
