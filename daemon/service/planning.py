"""Planning off the event loop: one worker PROCESS (spawn), progress through a queue.

The daemon submits a ``PlanRequest`` (plain data) to a ``ProcessPoolExecutor`` with one spawned
worker; the worker builds or loads the scene, calls ``planner.mission.outer_loop.plan_mission`` and
writes
the plan file with ``planner.io.plan_json.write_plan`` (atomic), returning the path and metrics. The
worker pushes progress dicts (``round``, ``coverage``, ``elapsed_s``, ``message``) into a
``multiprocessing`` queue handed over at worker start (``initializer``); the loop side polls it
at 10 Hz without blocking. The event loop, telemetry, status and commands keep running
throughout; a crash of the worker process fails the planning run, not the daemon, and the worker
dies with the daemon (even a SIGKILLed one: see ``_init_worker``).
"""

from __future__ import annotations

import asyncio
import contextlib
import importlib
import logging
import multiprocessing as mp
import os
import queue as queue_mod
import select
import signal
import threading
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import asdict, dataclass
from typing import Any

from daemon.errors import DaemonError

log = logging.getLogger(__name__)

DEFAULT_WORKER = "daemon.service.planning:plan_in_worker"
PARENT_WATCH_S = 0.5  # without pidfds: how often a worker looks whether its parent lives
PROGRESS_POLL_S = 0.1  # the loop side reads the progress queue at 10 Hz
KILL_JOIN_S = 2.0  # per worker process stopped by ``kill``


@dataclass(frozen=True)
class PlanRequest:
    """Everything the worker needs, as plain picklable data."""

    request_id: str
    scene: str
    origin: dict[str, float] | None
    ground_z_m: float | None
    params: dict[str, Any]
    n_uavs: int
    launch_enu_m: list[list[float]] | None
    seed: int
    out_path: str


class PlanningFailed(DaemonError):
    """The planning run raised, timed out or its worker process died."""


_progress_queue: Any = None
_request_id = ""


def _init_worker(q: Any, parent_pid: int) -> None:
    """Worker start: keep the progress queue; die with the daemon.

    A SIGKILLed daemon cannot stop its pool, so the worker watches for it: Linux
    ``PR_SET_PDEATHSIG`` (SIGKILL when the parent dies) and, everywhere, a thread that exits the
    process once its parent exited (woken by a pidfd of the parent; where there is none, by
    its parent pid changing: re-parented to init).
    """
    global _progress_queue
    _progress_queue = q
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    if os.getppid() != parent_pid:  # the parent died before the prctl took effect
        os._exit(0)

    def watch() -> None:
        try:  # Linux >= 5.3: a pidfd of the parent turns readable when it exits
            fd = os.pidfd_open(parent_pid)
        except (AttributeError, OSError):  # elsewhere: look again every PARENT_WATCH_S
            while os.getppid() == parent_pid:
                time.sleep(PARENT_WATCH_S)
            os._exit(0)
        if os.getppid() == parent_pid:  # (else it died before the pidfd: a reused pid)
            select.select([fd], [], [])
        os._exit(0)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def progress_queue() -> Any:
    """The queue ``report_progress`` puts on in this process (None: reports go nowhere)."""
    return _progress_queue


def set_progress_queue(q: Any) -> None:
    """Where ``report_progress`` puts in this process: the worker process's queue
    (``_init_worker``), or the collector of a job run in-process (daemon.service.workers)."""
    global _progress_queue
    _progress_queue = q


def report_progress(info: dict[str, Any]) -> None:
    """Called in the worker: send one progress dict to the daemon (never blocks)."""
    if _progress_queue is None:
        return
    with contextlib.suppress(queue_mod.Full, ValueError, OSError):
        _progress_queue.put_nowait({"request_id": _request_id, **info})


def warm_up() -> bool:
    """Import the planner in the worker ahead of the first request (start-up takes seconds)."""
    # planner.params.planner_params loads every parameter model (the face planner.params is lazy)
    for name in ("numpy", "scipy.spatial", "trimesh", "planner.params.planner_params"):
        with contextlib.suppress(ImportError):
            importlib.import_module(name)
    # the search's compiled kernels (numba's import and first calls: ~0.5 s per process), so
    # that the first plan's warm-up thread finds them loaded (planner.search.kernel_warmup)
    from planner.params import VehicleLimits
    from planner.search import warm_kernels

    warm_kernels(VehicleLimits())
    return True


def run_job(worker_spec: str, req_dict: dict[str, Any]) -> dict[str, Any]:
    """Runs in the worker process: tag progress with the request id, call the worker."""
    global _request_id
    _request_id = str(req_dict.get("request_id", ""))
    return _resolve(worker_spec)(req_dict)


def plan_in_worker(req_dict: dict[str, Any]) -> dict[str, Any]:
    """The worker's job: scene -> plan_mission -> plan file. Returns path and metrics."""
    import numpy as np

    from planner.io import write_plan
    from planner.mission import plan_mission
    from planner.params import GeoOrigin, PlannerParams

    req = PlanRequest(**req_dict)
    origin = GeoOrigin(**req.origin) if req.origin else None
    report_progress({"round": 0, "coverage": 0.0, "elapsed_s": 0.0,
                     "message": f"building scene {req.scene}"})
    from planner.scene import SCENE_NAMES, build_scene
    if req.scene in SCENE_NAMES:
        scene = build_scene(req.scene, origin)
    else:
        from planner.scene import load_scene

        params0 = PlannerParams.model_validate(req.params)
        scene = load_scene(req.scene, origin or GeoOrigin(), req.ground_z_m,
                           params0.scene_limits)
    params = PlannerParams.model_validate(req.params)
    launch = np.asarray(req.launch_enu_m, dtype=float) if req.launch_enu_m else None
    plan = plan_mission(scene, params, req.n_uavs, launch, req.seed, report_progress)
    write_plan(plan, req.out_path)
    return {"path": req.out_path, "metrics": dict(plan.metrics)}


def _resolve(spec: str) -> Callable[[dict[str, Any]], dict[str, Any]]:
    mod, _, attr = spec.partition(":")
    fn = getattr(importlib.import_module(mod), attr)
    if not callable(fn):
        raise DaemonError(f"planning worker {spec} is not callable")
    return fn


class PlanningWorker:
    """The daemon's planning process pool (one spawned process, started once)."""

    def __init__(self, worker: str = DEFAULT_WORKER) -> None:
        self._worker_spec = worker
        self._ctx = mp.get_context("spawn")
        self._queue: Any = None
        self._executor: ProcessPoolExecutor | None = None
        self.running: PlanRequest | None = None

    def _ensure(self) -> ProcessPoolExecutor:
        if self._executor is None:
            self._queue = self._ctx.Queue(maxsize=1000)
            self._executor = ProcessPoolExecutor(max_workers=1, mp_context=self._ctx,
                                                 initializer=_init_worker,
                                                 initargs=(self._queue, os.getpid()))
            self._executor.submit(warm_up)
        return self._executor

    def start(self) -> None:
        """Start the worker process now (imports take seconds; better before the first plan)."""
        self._ensure()

    async def plan(self, req: PlanRequest, on_progress: Callable[[dict[str, Any]], None],
                   timeout_s: float) -> dict[str, Any]:
        """Run one planning request; raises ``PlanningFailed``."""
        ex = self._ensure()
        loop = asyncio.get_running_loop()
        self.running = req
        t0 = time.monotonic()
        fut = loop.run_in_executor(ex, run_job, self._worker_spec, asdict(req))
        try:
            while True:
                done, _ = await asyncio.wait({fut}, timeout=PROGRESS_POLL_S)
                self._drain(req.request_id, on_progress)
                if done:
                    break
                if time.monotonic() - t0 > timeout_s:
                    self.kill()
                    raise PlanningFailed(f"planning took longer than {timeout_s:.0f} s")
            with self._worker_errors():
                return fut.result()
        finally:
            self.running = None

    async def call(self, spec: str, payload: dict[str, Any], timeout_s: float) -> dict[str, Any]:
        """Run ``module:function(payload)`` in the worker process (a short job between planning
        runs, e.g. the plan check of ``start``); raises ``PlanningFailed``."""
        ex = self._ensure()
        fut = asyncio.get_running_loop().run_in_executor(ex, run_job, spec, payload)
        try:
            with self._worker_errors(passthrough=(TimeoutError,)):  # wait_for's own timeout
                return await asyncio.wait_for(fut, timeout_s)
        except TimeoutError:
            self.kill()
            raise PlanningFailed(f"{spec} took longer than {timeout_s:.0f} s") from None

    @contextlib.contextmanager
    def _worker_errors(self, passthrough: tuple[type[BaseException], ...] = ()
                       ) -> Iterator[None]:
        """A worker's failure as PlanningFailed (a dead worker process named as such; the
        daemon's own errors, which pickle with their fields, and ``passthrough`` pass as they
        are)."""
        try:
            yield
        except BrokenProcessPool as err:
            self._executor = None
            raise PlanningFailed("the planning worker process died") from err
        except DaemonError:
            raise
        except passthrough:
            raise
        except Exception as err:
            raise PlanningFailed(f"{type(err).__name__}: {err}") from err

    def _drain(self, request_id: str, cb: Callable[[dict[str, Any]], None]) -> None:
        q = self._queue
        if q is None:
            return
        for _ in range(1000):
            try:
                item = q.get_nowait()
            except (queue_mod.Empty, OSError, ValueError):
                return
            if isinstance(item, dict) and item.get("request_id") == request_id:
                cb(item)

    def kill(self) -> None:
        """Stop the worker process at once (shutdown, timeout)."""
        ex, self._executor = self._executor, None
        if ex is None:
            return
        procs = list(getattr(ex, "_processes", {}).values())
        ex.shutdown(wait=False, cancel_futures=True)
        for p in procs:
            with contextlib.suppress(Exception):
                p.terminate()
        for p in procs:
            with contextlib.suppress(Exception):
                p.join(KILL_JOIN_S)
        if self._queue is not None:
            with contextlib.suppress(Exception):
                self._queue.close()
                self._queue.cancel_join_thread()
            self._queue = None
