"""Shared test setup: Warp on the CPU, quiet, compiled kernels cached on disk across runs."""

import os
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared"
sys.path.insert(0, str(Path(__file__).resolve().parent))  # tests/reference.py and friends


@pytest.fixture(scope="session")
def wp():
    """Warp, initialised quietly (the renderer does the same on first use)."""
    from vrwarp.device import ensure_warp

    ensure_warp()
    import warp

    return warp


@pytest.fixture(scope="session")
def shared_dir():
    return SHARED


def real_data(name: str) -> Path:
    """A file of ../shared/real-data, or skip the test when the folder is absent."""
    path = SHARED / "real-data" / name
    if not path.exists():
        pytest.skip(f"{path} not present")
    return path




def pytest_addoption(parser):
    parser.addoption("--device", default=os.environ.get("VRWARP_TEST_DEVICE", "cpu"),
                     help="render device of the image tests (tests/test_images.py): cpu (default) or cuda[:N]; "
                          "skipped where that device is absent (also VRWARP_TEST_DEVICE)")


@pytest.fixture(scope="session")
def render_device(request):
    """The device the image tests render on (``pytest --device cuda``); skips when it is not there."""
    name = request.config.getoption("--device")
    if name != "cpu":
        from vrwarp.device import ensure_warp

        ensure_warp()
        import warp

        if name not in [d.alias for d in warp.get_devices()] and not (name == "cuda" and warp.is_cuda_available()):
            pytest.skip(f"--device {name}: not available on this machine")
    return name
