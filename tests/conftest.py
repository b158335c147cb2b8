"""Shared test setup: Warp on the CPU, quiet, compiled kernels cached on disk across runs."""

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


