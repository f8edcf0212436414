"""Where a re-plan's planner work runs: the injected planning worker of the re-planners
(fleet.mission.replanner.LocalReplanner; issue 12, one clock and virtual time in tests).

``PlanningExecutor`` is the one interface: ``run(fn, *args)`` returns an awaitable of
``fn(*args)``, ``close()`` releases it. The caller chooses the implementation, product code never
looks at which it got:

- ``ProcessPlanningExecutor`` (``reconfleet fly``, the default of ``LocalReplanner``): one
  spawned process, so the planner never shares the GIL with the setpoint loop; ``fn`` and its
  arguments cross by pickle and run in that process on the real clock.
- ``daemon.service.planning.WorkerPlanningExecutor`` (the daemon): the same over the daemon's
  own planning worker process.
- ``InlinePlanningExecutor`` (virtual-time flights, tests/test_vt_*.py): ``fn`` runs at once,
  synchronously, in the caller's thread; then the awaitable waits ``latency_s`` on the running
  loop's clock before it yields the result (0: at once). Under ``fleet.stream.VirtualTimeLoop``
  the planner's CPU time takes no virtual time, so ``latency_s`` is how long the re-plan appears
  to take to the mission (its splice deadline reads the same clock): a scenario chooses it, the
  machine's load does not.

An exception of ``fn`` reaches the awaiting caller in both (the process pool's own errors too).
Worker-side state (a prepared scene) lives in the module of ``fn`` in the process that runs it;
keyed by a caller's token (fleet.mission.replanner).
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable
from typing import Any, Protocol, TypeVar, runtime_checkable

T = TypeVar("T")


@runtime_checkable
class _PlanningExecutor(Protocol):
    """Runs planner work for a re-planner (see the module docstring)."""

    def run(self, fn: Callable[..., T], *args: Any) -> Awaitable[T]:
        """An awaitable of ``fn(*args)`` (its exception raised on await)."""
        ...

    def close(self) -> None:
        """Release the worker; work still queued is cancelled."""
        ...


class _ProcessPlanningExecutor:
    """One spawned planning process (``concurrent.futures.ProcessPoolExecutor``, one worker),
    started on the first ``run``; ``fn`` must be a module-level function (pickled by name)."""

    def __init__(self) -> None:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        self._pool = ProcessPoolExecutor(max_workers=1, mp_context=mp.get_context("spawn"))

    def run(self, fn: Callable[..., T], *args: Any) -> Awaitable[T]:
        return asyncio.wrap_future(self._pool.submit(fn, *args))

    def close(self) -> None:
        self._pool.shutdown(wait=False, cancel_futures=True)


class InlinePlanningExecutor:
    """``fn(*args)`` run synchronously in the caller's thread, its result awaited
    ``latency_s`` (seconds of the running loop's clock, virtual under VirtualTimeLoop) later.
    ``calls``: how many ``run`` calls were made (a test reads it)."""

    def __init__(self, latency_s: float = 0.0) -> None:
        if latency_s < 0.0:
            raise ValueError(f"latency_s must be >= 0, got {latency_s}")
        self.latency_s = latency_s
        self.calls = 0
        self._closed = False

    def run(self, fn: Callable[..., T], *args: Any) -> Awaitable[T]:
        if self._closed:
            raise RuntimeError("the inline planning executor is closed")
        self.calls += 1
        try:
            out = fn(*args)
        except Exception as err:  # raised on await, as from a process
            return self._later(None, err)
        return self._later(out, None)

    async def _later(self, out: Any, err: Exception | None) -> Any:
        if self.latency_s > 0.0:
            await asyncio.sleep(self.latency_s)
        if err is not None:
            raise err
        return out

    def close(self) -> None:
        self._closed = True


__all__ = ["InlinePlanningExecutor"]
