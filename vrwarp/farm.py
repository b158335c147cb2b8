"""Frames on a Dask cluster: ``vrwarp render SCENE --workers N`` or ``--scheduler tcp://HOST:PORT``.

The only module of vrwarp that imports Dask, and only inside functions: the
``distributed`` extra (``pip install 'vrwarp[distributed]'``) is optional.

Design (docs/scale.md has the user's side):

- **Distribution.** One Dask task per frame, all submitted at once with unique
  keys; Dask's scheduler hands a task to a worker when it has a free thread
  (queuing), so fast and slow workers balance themselves. The task is
  :func:`render_frame`: plain arguments (the scene's absolute path, the frame,
  the output path, the CLI's setting overrides); no image ever travels.
- **Scene opened once per worker.** A worker process keeps the
  :class:`~vrwarp.usd.UsdScene` of a path in its :class:`WorkerState` (a Dask worker
  plugin; keyed by path, mtime and size, so an edited scene is re-opened), with a lock because
  USD stage reads are not re-entrant; the UsdScene's own data cache then serves
  the frames. Warp initialises itself on the worker's first frame.
- **Writing.** The worker writes its frame with :func:`vrwarp.jobs.write_rendered`
  (temporary name in the destination folder, then ``os.replace``) into the output
  folder, which must be shared by all machines, and returns a small dict of
  timings. The client never holds a frame, so memory on the client does not
  grow with the frame count or size.
- **Retries.** A worker that dies (killed, out of memory, machine lost) has the
  tasks it was running re-run on other workers by the Dask scheduler (up to
  ``distributed.scheduler.allowed-failures`` deaths per frame, 3 by default,
  then :class:`distributed.scheduler.KilledWorker` ends the run with exit 1).
  Exceptions raised by a frame are not retried: they are deterministic (a bad
  scene exits 2, a render failure 1) and cancel the frames not yet finished.
  Whatever a killed worker left under a temporary name is removed by the
  client at the end; a final name only ever holds a complete frame.
- **Resume.** ``--resume`` is checked by the worker that gets the frame, exactly
  as in a serial run: a frame whose file passes the writer's verification (its
  sidecar's size and SHA-256, a whole decode at the frame's size) is skipped (and counted as finished by the progress bar).
- **Threads per frame.** Unless ``--threads`` is given, a frame uses
  ``cores // (Dask worker threads on that host)`` threads, at least 1: with
  ``--workers 2`` on a 2-core machine each process renders its frame with one
  thread, so the two processes do not oversubscribe the cores.
"""

from __future__ import annotations

import dataclasses
import os
import re
import threading
import time
import uuid
import warnings

from .errors import InputError, RenderError, VrwarpError

INSTALL_HINT = "pip install 'vrwarp[distributed]'"
# no dashboard, and its HTTP server (health checks) on a free port: a LocalCluster never
# fights another one over port 8787 nor warns about it
QUIET_SCHEDULER = {"dashboard": False, "dashboard_address": "127.0.0.1:0"}


def available() -> bool:
    """True when Dask distributed can be imported."""
    try:
        import distributed  # noqa: F401
    except ImportError:
        return False
    return True


_ADDRESS = re.compile(r"(?:(tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):(\d{1,5})")


def check_address(address) -> str:
    """A Dask scheduler address as ``[PROTOCOL://]HOST:PORT`` (tcp, tls, ucx, ws, wss), else an InputError."""
    m = _ADDRESS.fullmatch(str(address).strip())
    if m is None or not 0 < int(m.group(3)) < 65536:
        raise InputError(f"--scheduler {address!r}: expected a Dask scheduler address such as "
                         f"tcp://127.0.0.1:8786 (PROTOCOL://HOST:PORT)", field="--scheduler")
    return str(address).strip()


def connect(address: str, timeout: float):
    """A Dask Client for the scheduler at ``address``, within ``timeout`` seconds or an InputError.

    distributed's own timeout does not bound a handshake with a peer that accepts and never
    answers, so the scheduler is first asked who it is (``identity``) under a hard deadline: a
    silent peer, garbage or another kind of server is refused before any Client exists."""
    address = check_address(address)
    if not timeout > 0:
        raise InputError(f"--timeout: expected a number of seconds > 0, got {timeout!r}", field="--timeout")
    import asyncio

    from distributed import Client
    from distributed.comm import connect as comm_connect

    async def identity():
        comm = await comm_connect(address, timeout=timeout)
        try:
            await comm.write({"op": "identity"})
            return await comm.read()
        finally:
            await comm.close()

    box: dict = {}

    def probe():  # its own event loop, on a daemon thread that may be abandoned
        try:
            # a little past the connect timeout: a refused port reports itself as such first
            box["reply"] = asyncio.run(asyncio.wait_for(identity(), timeout + 0.5))
        except BaseException as exc:  # noqa: BLE001 - reported below, in the caller's thread
            box["error"] = exc

    thread = threading.Thread(target=probe, name="vrwarp-dask-probe", daemon=True)
    thread.start()
    thread.join(timeout + 1.5)
    reply, exc = box.get("reply"), box.get("error")
    if thread.is_alive() or isinstance(exc, (TimeoutError, asyncio.TimeoutError)):
        raise InputError(f"--scheduler {address}: no answer from a Dask scheduler within {timeout:g} s "
                         f"(--timeout); is it a Dask scheduler, and reachable?", field="--scheduler")
    if exc is not None:
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler there "
                         f"({type(exc).__name__}: {str(exc)[:200]})", field="--scheduler") from None
    if not (isinstance(reply, dict) and reply.get("type") == "Scheduler"):
        raise InputError(f"--scheduler {address}: the server there is not a Dask scheduler", field="--scheduler")
    try:
        return Client(address, timeout=timeout, set_as_default=False)
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {address}: cannot connect to a Dask scheduler there "
                         f"({type(exc).__name__}: {exc})", field="--scheduler") from None


def require(flag: str = "--workers") -> None:
    """An InputError (exit 2) naming the flag when Dask distributed is missing."""
    if not available():
        raise InputError(f"{flag} needs Dask distributed, which is not installed: {INSTALL_HINT} "
                         f"(or pip install 'dask[distributed]'); without the flag frames render in this process")


@dataclasses.dataclass(frozen=True)
class FrameJob:
    """What every frame task of one run shares (small and picklable).

    ``scene`` is an absolute path that must name the same file on every worker;
    ``overrides`` are the CLI's changes to the scene's render settings (see
    :func:`vrwarp.cli.render.overrides_from_args`); ``host_threads`` maps a worker host
    to the Dask worker threads on it (for the default threads per frame).
    """

    scene: str
    overrides: dict
    resume: bool = False
    opaque: bool | None = None  # 8-bit files opaque (None: when the render has a background)
    host_threads: dict = dataclasses.field(default_factory=dict)
    error_estimate: bool = False  # each frame's PSNR estimate, in its metadata and the task's result


# ----------------------------------------------------------------------------- the worker side

PLUGIN_NAME = "vrwarp"


def _worker_state():
    """This worker's registered :class:`~vrwarp.farm_worker.WorkerState`, or a fresh one outside a Dask
    worker (or before registration)."""
    from distributed import get_worker

    from .farm_worker import WorkerState

    try:
        state = get_worker().plugins.get(PLUGIN_NAME)
    except ValueError:  # not in a worker
        state = None
    return state if state is not None else WorkerState()  # its renderer None: vrwarp.render's default


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


def _worker_identity() -> tuple[str, int]:
    """(worker address, Dask threads of this worker); ('', 1) outside a Dask worker."""
    try:
        from distributed import get_worker

        w = get_worker()
    except (ImportError, ValueError):
        return "", 1
    nthreads = getattr(getattr(w, "state", None), "nthreads", None) or getattr(w, "nthreads", 1)
    return w.address, int(nthreads)


def default_threads(host_threads: dict) -> int:
    """Threads per frame on this worker: cores // Dask worker threads on this host (at least 1)."""
    address, own = _worker_identity()
    slots = own
    if address:
        from distributed.comm import get_address_host

        slots = max(own, int(host_threads.get(get_address_host(address), own)))
    return max(1, _cores() // max(1, slots))


def render_frame(job: FrameJob, frame: int, path: str) -> dict:
    """The task: render one frame of ``job.scene`` and write it to ``path`` atomically.

    Returns a small dict: frame, status ('rendered' or 'skipped'), timings,
    sample counts, the worker's pid and host, threads used, how many times this
    process has opened the scene, and the text of any warnings raised.
    """
    from . import jobs

    t0 = time.perf_counter()
    overrides = dict(job.overrides)
    if overrides.get("threads") is None:
        overrides["threads"] = default_threads(job.host_threads)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        state = _worker_state()
        usd, lock = state.open_scene(job.scene)
        with lock:
            scene, settings = usd.frame(frame)
        settings = jobs.apply_overrides(settings, overrides)
        result = {"frame": int(frame), "path": path, "pid": os.getpid(), "host": os.uname().nodename,
                  "threads": settings.threads, "scene_opens": state.opens.get(job.scene, 0),
                  "read": time.perf_counter() - t0, "render": 0.0, "write": 0.0,
                  "samples_taken": 0, "samples_nominal": 0}
        if job.resume and jobs.frame_done(path, settings):
            result["status"] = "skipped"
        else:
            rendered = jobs.render_frame(scene, settings, frame, state.renderer, keep_cause=False,
                                         error_estimate=job.error_estimate)
            t2 = time.perf_counter()
            meta = jobs.frame_metadata(frame, rendered, settings, jobs.scene_metadata(job.scene, usd))
            jobs.write_rendered(path, rendered, meta, settings, opaque=job.opaque)
            result.update(status="rendered", render=rendered.seconds, write=time.perf_counter() - t2,
                          samples_taken=rendered.samples_taken, samples_nominal=rendered.samples_nominal,
                          estimate={k: rendered.stats[k] for k in (*jobs.ESTIMATE_KEYS, "planes")
                                    if k in rendered.stats} if job.error_estimate else None)
    result["warnings"] = [str(w.message) for w in caught]
    return result


# ----------------------------------------------------------------------------- the client side


class Farm:
    """A Dask client on a new LocalCluster (``workers``) or an existing scheduler (``scheduler``).

    Use as a context manager; closing shuts the LocalCluster down (an existing
    cluster is left running, only the client disconnects).
    """

    def __init__(self, workers: int | None = None, scheduler: str | None = None, *,
                 connect_timeout: float = 30.0, worker_timeout: float = 120.0):
        if (workers is None) == (scheduler is None):
            raise InputError("Farm: give exactly one of workers (a LocalCluster) or scheduler (an address)")
        require("--scheduler" if scheduler else "--workers")
        import logging

        from distributed import Client, LocalCluster

        self.cluster = None
        self.client = None
        try:
            if scheduler is not None:
                self.client = connect(scheduler, connect_timeout)
                self.description = f"the Dask cluster at {scheduler}"
            else:
                if workers < 1:
                    raise InputError(f"--workers: expected a positive integer, got {workers}")
                self.cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=None,
                                            scheduler_kwargs=QUIET_SCHEDULER,
                                            # frame errors and warnings come back with the results; at ERROR a
                                            # worker could still log a heartbeat lost while the cluster shuts down
                                            silence_logs=logging.CRITICAL)
                self.client = Client(self.cluster, timeout=connect_timeout, set_as_default=False)
                self.description = "a LocalCluster"
            try:
                self.client.wait_for_workers(1, timeout=worker_timeout)
                from .farm_worker import WorkerState

                self.client.register_plugin(WorkerState(), name=PLUGIN_NAME)
            except (TimeoutError, OSError) as exc:
                where = scheduler or "the LocalCluster"
                raise InputError(f"no Dask worker joined {where} within {worker_timeout:g} s "
                                 f"(start some with: dask worker {scheduler or 'ADDRESS'})") from exc
        except BaseException:
            self.close()
            raise

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def close(self) -> None:
        client, cluster = self.client, self.cluster
        self.client = self.cluster = None
        if client is not None:
            try:
                client.close(timeout=30)
            except Exception:  # noqa: BLE001 - closing must not hide the real error
                pass
        if cluster is not None:
            try:
                cluster.close(timeout=30)
            except Exception:  # noqa: BLE001
                pass

    def host_threads(self) -> dict:
        """Dask worker threads per host (the default threads per frame divides a host's cores by it)."""
        from distributed.comm import get_address_host

        out: dict = {}
        for addr, w in self.client.scheduler_info(n_workers=-1).get("workers", {}).items():
            host = w.get("host") or get_address_host(addr)
            out[host] = out.get(host, 0) + int(w.get("nthreads", 1))
        return out

    def worker_count(self) -> int:
        return len(self.client.scheduler_info(n_workers=-1).get("workers", {}))

    def run(self, job: FrameJob, paths: dict, on_result=None, timeout: float | None = None) -> list[dict]:
        """Render ``paths`` ({frame: output path}); returns the task results in the order they finished.

        ``on_result(result)`` is called on the client as each frame finishes.
        ``timeout`` (seconds) bounds the whole run (RenderError when exceeded).
        The first failing frame cancels the others and its error is raised.
        """
        from distributed import as_completed
        from distributed.scheduler import KilledWorker

        client = self.client
        job = dataclasses.replace(job, host_threads=self.host_threads())
        _remove_temps(paths.values())
        run_id = uuid.uuid4().hex[:12]
        futures = {}
        for f, path in paths.items():
            fut = client.submit(render_frame, job, int(f), str(path), key=f"vrwarp-{run_id}-frame-{f}", pure=False)
            futures[fut] = f
        results = []
        try:
            for fut in as_completed(list(futures), loop=client.loop, timeout=timeout):
                f = futures.pop(fut)
                try:
                    res = fut.result()
                except KilledWorker as exc:
                    raise RenderError(f"frame {f}: every Dask worker that ran it died ({exc})") from None
                except VrwarpError:
                    raise
                except Exception as exc:  # noqa: BLE001
                    hint = (" (is vrwarp installed in the Dask workers' Python environment?)"
                            if isinstance(exc, ImportError) else "")
                    raise RenderError(f"frame {f}: {type(exc).__name__}: {exc}{hint}") from None
                finally:
                    fut.release()
                results.append(res)
                if on_result is not None:
                    on_result(res)
        except TimeoutError:
            raise RenderError(f"the farm did not finish within {timeout:g} s; "
                              f"{len(futures)} frame(s) unfinished") from None
        finally:
            if futures:
                try:
                    client.cancel(list(futures))
                except Exception:  # noqa: BLE001
                    pass
        _remove_temps(paths.values())  # left by killed workers
        return results


def _remove_temps(paths) -> None:
    from .jobs import remove_stale_temps

    for path in paths:
        remove_stale_temps(path)


def render_frames(scene, paths: dict, overrides: dict | None = None, *, workers: int | None = None,
                  scheduler: str | None = None, resume: bool = False, on_result=None,
                  timeout: float | None = None) -> list[dict]:
    """Render frames of a USD scene on a Dask cluster; the Python face of ``vrwarp render --workers``.

    ``paths`` maps frame numbers to output files (absolute, on a filesystem every
    worker sees). Returns the per-frame results (see :func:`render_frame`).
    """
    job = FrameJob(scene=os.path.abspath(scene), overrides=dict(overrides or {}), resume=resume)
    paths = {int(f): os.path.abspath(p) for f, p in paths.items()}
    with Farm(workers=workers, scheduler=scheduler) as farm:
        return farm.run(job, paths, on_result=on_result, timeout=timeout)


__all__ = ["FrameJob", "Farm", "available", "require", "render_frame", "render_frames", "default_threads",
           "INSTALL_HINT"]
