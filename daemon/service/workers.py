"""Where the daemon's planning and plan checks run: the ``Worker`` interface and its in-process
implementation.

``Worker`` is what the controllers use (daemon.service.planning_ops: ``plan``;
daemon.service.flight_gate and daemon.service.replan_ops: ``call``). The daemon's default is
``daemon.service.planning.PlanningWorker``, one spawned process: planning takes seconds to
minutes of CPU and must not stall the event loop that streams setpoints.

``InlineWorker`` runs the same jobs (``module:function`` specs, ``PlanRequest``) in the calling
thread, on the event loop, to completion: for a daemon driven in virtual time
(fleet.stream.virtual_time; tests/vt_daemon_helpers.py), where a job in another process or thread
would let virtual time race ahead of it (every pending timer, a ``timeout_s`` included, would
fire while the job runs). The loop is blocked while a job runs, so virtual time stands still and
the job takes no virtual time; ``timeout_s`` is therefore not enforced (documented on the
methods). Progress the job reports (daemon.service.planning.report_progress) is handed to
``on_progress`` when the job has returned.
"""

from __future__ import annotations

import logging
import queue
from collections.abc import Callable
from dataclasses import asdict
from typing import Any, Protocol

from daemon.errors import DaemonError
from daemon.service import planning
from daemon.service.planning import PlanningFailed, PlanRequest

log = logging.getLogger(__name__)


class Worker(Protocol):
    """The daemon's planning worker (see the module docstring)."""

    running: PlanRequest | None

    def start(self) -> None:
        """Get ready for the first job (a worker process imports the planner meanwhile)."""

    async def plan(self, req: PlanRequest, on_progress: Callable[[dict[str, Any]], None],
                   timeout_s: float) -> dict[str, Any]:
        """Run one planning request; raises ``PlanningFailed``."""
        ...

    async def call(self, spec: str, payload: dict[str, Any], timeout_s: float
                   ) -> dict[str, Any]:
        """Run ``module:function(payload)``; raises ``PlanningFailed``."""
        ...

    def kill(self) -> None:
        """Stop at once what runs (shutdown, timeout, ``abort`` while planning)."""


class InlineWorker:
    """``Worker`` running every job in the calling thread (see the module docstring)."""

    def __init__(self, worker: str = planning.DEFAULT_WORKER) -> None:
        self._worker_spec = worker
        self.running: PlanRequest | None = None

    def start(self) -> None:
        """Nothing to start: jobs run in the calling thread."""

    async def plan(self, req: PlanRequest, on_progress: Callable[[dict[str, Any]], None],
                   timeout_s: float) -> dict[str, Any]:
        """The planning job, to completion (``timeout_s`` is not enforced: the module
        docstring); its progress reports go to ``on_progress`` afterwards, in order."""
        self.running = req
        progress: queue.SimpleQueue[dict[str, Any]] = queue.SimpleQueue()
        try:
            out = self._run(self._worker_spec, asdict(req), progress)
        finally:
            self.running = None
            while not progress.empty():
                on_progress(progress.get_nowait())
        return out

    async def call(self, spec: str, payload: dict[str, Any], timeout_s: float
                   ) -> dict[str, Any]:
        """``module:function(payload)``, to completion (``timeout_s`` is not enforced)."""
        return self._run(spec, payload, None)

    def kill(self) -> None:
        """Nothing runs between two calls (a job holds the thread until it returns)."""

    @staticmethod
    def _run(spec: str, payload: dict[str, Any],
             progress: queue.SimpleQueue[dict[str, Any]] | None) -> dict[str, Any]:
        """``planning.run_job`` here, with ``progress`` as the worker's progress queue."""
        before = planning.progress_queue()
        planning.set_progress_queue(progress)
        try:
            return planning.run_job(spec, payload)
        except DaemonError:
            raise
        except Exception as err:
            log.debug("inline job %s failed", spec, exc_info=True)
            raise PlanningFailed(f"{type(err).__name__}: {err}") from err
        finally:
            planning.set_progress_queue(before)


__all__ = ["InlineWorker", "Worker"]
