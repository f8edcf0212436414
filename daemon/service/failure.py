"""The service's failure path: an unexpected exception while a mission may fly owns the vehicles.

A cancellation puts the vehicles in Hold (fleet.mission.fleet_mission: "whoever cancelled owns
the vehicles"), and an exception escaping the daemon's TaskGroup body cancels every task of it,
the flight included. So ``FailurePath.owning()`` wraps the body (inside the TaskGroup, so the
flight task still runs): on any ``Exception`` it

1. records the failure (``record``): ``last_error`` in the status, an ``internal_error`` event
   (ERROR), and for the mission flying, its summary (``outcome`` ``failed``, ``error`` and
   ``daemon_error`` {``where``, ``type``, ``message``}) and state.json (FAILED) when the flight
   ends (daemon.service.mission_ops.MissionController.fail);
2. lands every airborne vehicle at once (daemon.service.shutdown.Shutdown.land_now: land, the
   wait bounded by ``flight.land_timeout_s`` + ``LAND_GRACE_S``, then each vehicle still in the
   air with a link landed by the daemon, daemon.service.keep_landing), shielded from a
   cancellation that comes meanwhile (re-raised once the landing is over);
3. re-raises: the daemon exits non-zero.

A lifetime task that fails (``Daemon._guard``: the event pump, the command loop, the status
and telemetry loops, a flight or command task) is recorded the same way and stops the daemon
through its normal stop sequence (pause, hold, land); the exit status is then 1 (``failed``).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import AsyncIterator
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from daemon.service.mission_context import MissionContext, MissionOutput
    from daemon.service.mission_ops import MissionController
    from daemon.service.shutdown import Shutdown

log = logging.getLogger(__name__)


class FailurePath:
    """See the module docstring."""

    def __init__(self, ctx: MissionContext, out: MissionOutput, missions: MissionController,
                 shutdown: Shutdown) -> None:
        self.ctx = ctx
        self.out = out
        self.missions = missions
        self.shutdown = shutdown
        #: what failed first ("<where>: <type>: <message>"), None: nothing
        self.error: str | None = None

    @property
    def failed(self) -> bool:
        return self.error is not None

    def record(self, err: BaseException, where: str) -> str:
        """Record ``err`` (raised in ``where``): status, event, the flying mission's summary."""
        text = f"{where}: {type(err).__name__}: {err}"
        log.error("internal error in %s", where, exc_info=err)
        if self.error is None:
            self.error = text
        self.ctx.last_error = text
        info = {"where": where, "type": type(err).__name__, "message": str(err)}
        self.missions.fail(text, info)
        self.out.event("internal_error", f"internal error in {text}", level="error",
                       data=info)
        return text

    @contextlib.asynccontextmanager
    async def owning(self) -> AsyncIterator[None]:
        """Around the daemon's TaskGroup body (see the module docstring)."""
        try:
            yield
        except Exception as err:
            text = self.record(err, "service")
            await self.land(text)
            raise

    async def land(self, reason: str) -> int:
        """Land every vehicle now (``Shutdown.land_now``), to the end even when cancelled
        meanwhile (the cancellation is raised after). Returns its exit status."""
        task = asyncio.ensure_future(self.shutdown.land_now(f"internal error ({reason})"))
        cancelled = False
        while True:
            try:
                rc = await asyncio.shield(task)
                break
            except asyncio.CancelledError:
                if task.done():
                    raise
                cancelled = True  # the landing goes on (bounded by the land timeouts)
                log.warning("cancelled while landing after an internal error: landing first")
        if cancelled:
            raise asyncio.CancelledError
        return rc


__all__ = ["FailurePath"]
