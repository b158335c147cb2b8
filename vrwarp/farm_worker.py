"""The state a Dask worker process keeps for vrwarp frames (imported on workers, never at package import)."""

from __future__ import annotations

import os
import threading

from distributed import WorkerPlugin

SCENES_KEPT = 2  # USD stages a worker keeps open


class WorkerState(WorkerPlugin):
    """What a worker process keeps between its frames: open scenes and a Renderer.

    Registered on every worker as a Dask worker plugin (``Farm`` does it), so the state lives on the
    worker object, not in a module global; outside a Dask worker each task opens afresh.
    ``setup``/``teardown`` are Dask's WorkerPlugin hooks.
    """

    def __init__(self):
        super().__init__()
        self.scenes: dict = {}  # (path, mtime, size) -> (UsdScene, lock)
        self.opens: dict = {}  # path -> how many times this process opened it (for tests and reports)
        self.lock = threading.Lock()
        self.renderer = None

    def __getstate__(self) -> dict:  # sent to the workers empty (a lock does not pickle)
        return {}

    def __setstate__(self, state: dict) -> None:
        self.__init__()

    def setup(self, worker=None) -> None:
        from .renderer import Renderer

        self.renderer = Renderer()

    def teardown(self, worker=None) -> None:
        if self.renderer is not None:
            self.renderer.close()

    def open_scene(self, path: str):
        """(UsdScene, lock) of ``path``, opened once per process while the file is unchanged."""
        try:
            st = os.stat(path)
        except OSError as exc:
            from .errors import SceneFileError

            raise SceneFileError(f"{path}: scene file not readable on the Dask worker at {os.uname().nodename} "
                                 f"({exc.strerror}); the scene, its data and the output folder must be at the "
                                 f"same paths on every worker") from None
        key = (path, st.st_mtime_ns, st.st_size)
        with self.lock:
            entry = self.scenes.get(key)
            if entry is None:
                from .usd import UsdScene

                for old in [k for k in self.scenes if k[0] == path]:  # an edited scene replaces its old version
                    del self.scenes[old]
                while len(self.scenes) >= SCENES_KEPT:
                    self.scenes.pop(next(iter(self.scenes)))
                entry = self.scenes[key] = (UsdScene(path), threading.Lock())
                self.opens[path] = self.opens.get(path, 0) + 1
            return entry
