"""What a folder holds, as a user sees their frames: sidecars (a frame's size and hash, beside it) left out,
temporary files kept (a test that finds one has found a leak)."""

from __future__ import annotations

import os
from pathlib import Path

from vrwarp.io.names import SIDECAR_SUFFIX


def listing(folder) -> list[str]:
    return sorted(n for n in os.listdir(Path(folder)) if not n.endswith(SIDECAR_SUFFIX))


def dead_pid() -> int:
    """The pid of a process that has ended (what a killed run leaves in its temporary names)."""
    import subprocess
    import sys

    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)


def killed_run_temp(path) -> Path:
    """The temporary name a killed run on this host would have left for ``path``."""
    from vrwarp.io.names import temp_name

    tmp = temp_name(Path(path))
    return tmp.with_name(tmp.name.replace(f"-{os.getpid()}.", f"-{dead_pid()}."))
