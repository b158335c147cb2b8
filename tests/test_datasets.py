"""vrwarp.datasets and ``vrwarp datasets``: the shared real-data folder, served over a loopback HTTP
server, is the mirror (checksums verified, a corrupted download refused). Nothing here leaves the
machine."""

from __future__ import annotations

import functools
import hashlib
import shutil
import threading
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import numpy as np
import pytest

from vrwarp import datasets
from vrwarp.cli import main
from vrwarp.errors import InputError

from conftest import SHARED

REAL_DATA = SHARED / "real-data"
NEGHIP = "neghip_66x66x66_uint8"

needs_real_data = pytest.mark.skipif(not (REAL_DATA / f"{NEGHIP}.npy").is_file(),
                                     reason="the shared real-data folder is absent")


class _Mirror:
    """A folder served on 127.0.0.1 in a thread; ``requests`` lists the paths asked for."""

    def __init__(self, folder: Path):
        self.requests: list[str] = []
        mirror = self

        class Handler(SimpleHTTPRequestHandler):
            def do_GET(self):
                mirror.requests.append(self.path)
                super().do_GET()

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(Handler, directory=str(folder)))
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/"
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(timeout=10)


@pytest.fixture
def env(monkeypatch, tmp_path):
    """A clean environment: the data folder in tmp, no mirror, no proxy for the loopback server."""
    for var in ("http_proxy", "HTTP_PROXY", "https_proxy", "HTTPS_PROXY", "all_proxy", "ALL_PROXY"):
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("NO_PROXY", "127.0.0.1,localhost")
    monkeypatch.setenv("no_proxy", "127.0.0.1,localhost")
    monkeypatch.delenv(datasets.DATA_URL_ENV, raising=False)
    data = tmp_path / "data"
    monkeypatch.setenv(datasets.DATA_DIR_ENV, str(data))
    return data


def _serve(monkeypatch, folder: Path) -> _Mirror:
    mirror = _Mirror(folder)
    monkeypatch.setenv(datasets.DATA_URL_ENV, mirror.url)
    return mirror


@pytest.fixture
def mirror(env, monkeypatch):
    if not (REAL_DATA / f"{NEGHIP}.npy").is_file():
        pytest.skip("the shared real-data folder is absent")
    m = _serve(monkeypatch, REAL_DATA)
    yield m
    m.close()


def test_registry_names_and_info():
    assert datasets.names() == ["headsq_ct_64x64x93_int16", NEGHIP, "chi_combustion_50x50x50_float32",
                                "cth_vf_armor_128x64x64_rectilinear", "silicon"]
    for name in datasets.names():
        i = datasets.info(name)
        assert i["files"][0].endswith(".npy") and i["files"][1].endswith(".json")
        assert set(i["sha256"]) == set(i["files"]) and all(len(h) == 64 for h in i["sha256"].values())
        assert i["source"] and i["licence"]
    assert "BSD-3" in datasets.info(NEGHIP)["licence"] and "neghip.slc" in datasets.info(NEGHIP)["source"]
    assert "126ee906165a8b2f984f08259a4a2d32cf3b3409" in datasets.info(NEGHIP)["source"]


@needs_real_data
def test_registry_hashes_match_the_shared_files():
    for name in datasets.names():
        i = datasets.info(name)
        folder = datasets.PACKAGED_DIR if i["packaged"] else REAL_DATA
        for f in i["files"]:
            data = (folder / f).read_bytes()
            assert hashlib.sha256(data).hexdigest() == i["sha256"][f], f
            assert len(data) == i["bytes"][f], f


def test_fetch_checks_and_does_not_download_twice(mirror, env):
    assert datasets.path(NEGHIP) is None
    p = datasets.fetch(NEGHIP)
    assert p == env / f"{NEGHIP}.npy" and p.is_file() and (env / f"{NEGHIP}.json").is_file()
    assert hashlib.sha256(p.read_bytes()).hexdigest() == datasets.info(NEGHIP)["sha256"][p.name]
    assert np.load(p).shape == (66, 66, 66)
    assert datasets.path(NEGHIP) == p
    n = len(mirror.requests)
    assert n == len(datasets.info(NEGHIP)["files"])
    assert datasets.fetch(NEGHIP) == p
    assert len(mirror.requests) == n, "fetched again although the files are present and match"


def test_corrupted_download_is_refused(env, monkeypatch, tmp_path):
    if not (REAL_DATA / f"{NEGHIP}.npy").is_file():
        pytest.skip("the shared real-data folder is absent")
    bad = tmp_path / "bad-mirror"
    bad.mkdir()
    for f in datasets.info(NEGHIP)["files"]:
        (bad / f).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(REAL_DATA / f, bad / f)
    raw = bytearray((bad / f"{NEGHIP}.npy").read_bytes())
    raw[-1] ^= 0xFF
    (bad / f"{NEGHIP}.npy").write_bytes(bytes(raw))
    m = _serve(monkeypatch, bad)
    try:
        with pytest.raises(InputError, match=rf"{NEGHIP}\.npy.*SHA-256"):
            datasets.fetch(NEGHIP)
    finally:
        m.close()
    assert not (env / f"{NEGHIP}.npy").exists()
    assert not [p for p in env.rglob("*") if p.is_file() and p.name != f"{NEGHIP}.json"
                and not p.name.endswith(".txt")], "a partial download was left behind"
    assert datasets.path(NEGHIP) is None


def test_silicon_is_packaged_and_needs_no_mirror(env):
    p = datasets.fetch("silicon")
    assert p == datasets.PACKAGED_DIR / "si_qe_density_cubic48.npy" and p.is_file()
    assert datasets.path("silicon") == p
    assert not env.exists(), "silicon must not be copied anywhere"


def test_unknown_name_suggests_close_matches(env):
    with pytest.raises(InputError, match="did you mean neghip_66x66x66_uint8"):
        datasets.fetch("neghip_66x66x66")
    with pytest.raises(InputError, match="unknown data set"):
        datasets.info("nothing-like-it")
    with pytest.raises(InputError, match="did you mean silicon"):
        datasets.path("silcon")


def test_no_mirror_says_what_to_set(env):
    with pytest.raises(InputError) as exc:
        datasets.fetch(NEGHIP)
    text = str(exc.value)
    assert "VRWARP_DATA_URL" in text and "neghip.slc" in text and "BSD-3" in text
    assert not env.exists()


def test_unreachable_mirror_is_an_input_error(env, monkeypatch):
    (env.parent / "empty").mkdir()
    m = _Mirror(env.parent / "empty")
    monkeypatch.setenv(datasets.DATA_URL_ENV, m.url)
    try:
        with pytest.raises(InputError, match="cannot download"):
            datasets.fetch(NEGHIP)  # 404 for every file
    finally:
        m.close()


def test_default_data_dir_is_the_user_cache(monkeypatch):
    import pooch

    monkeypatch.delenv(datasets.DATA_DIR_ENV, raising=False)
    assert datasets.data_dir() == Path(pooch.os_cache("vrwarp"))


def test_cli_fetch_and_list(mirror, env, capsys):
    assert main(["datasets", "fetch", NEGHIP]) == 0
    out = capsys.readouterr().out
    assert str(env / f"{NEGHIP}.npy") in out and str(env / f"{NEGHIP}.json") in out
    assert main(["datasets", "list"]) == 0
    out = capsys.readouterr().out
    lines = {line.split()[0]: line for line in out.splitlines() if line and not line.endswith(")")}
    assert "present" in lines[NEGHIP] and "BSD-3" in lines[NEGHIP]
    assert "missing" in lines["headsq_ct_64x64x93_int16"]
    assert "packaged" in lines["silicon"] and "GPL-2" in lines["silicon"]


def test_cli_errors_exit_2_with_one_line(env, capsys):
    assert main(["datasets", "fetch", NEGHIP]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "VRWARP_DATA_URL" in err
    assert main(["datasets", "fetch", "neghp"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "did you mean" in err
