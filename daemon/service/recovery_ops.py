"""Flying an interrupted mission down again: ``MissionRecovery`` is the start-up half of the
daemon's flight operations (daemon.service.mission_ops.MissionController flies what it
prepares, as any mission).

- ``prepare``: the newest recoverable unfinished mission (daemon.service.recovery), made ready
  to fly (``prepare_recovery``: a RecoveryMission attached again) or, between two sorties, to
  continue in SWAP (daemon.service.swap_recovery); a mission that cannot be recovered is said
  in the log, the status (``recovery.error``) and the events, and the daemon stays IDLE.
- ``enter``: the recovered mission becomes the daemon's (its plan, the status's ``recovery``
  record), state RECOVERING.
- ``fly``: the flight, then the recovery record says whether its summary was written;
  ``finished``: once it is, the mission is no longer listed unfinished.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.service.mission_context import MissionContext, MissionFactory, MissionOutput
from daemon.service.persistence import MissionLog
from daemon.service.planning_ops import PlanLoader, plan_info
from daemon.service.recovery import (
    Recovered,
    RecoveryFactory,
    RecoveryFailed,
    prepare_recovery,
    recoverable,
)
from daemon.service.swap_recovery import SwapRecovered, in_swap, prepare_swap_recovery

if TYPE_CHECKING:
    from fleet import MissionHandle

__all__ = ["MissionRecovery", "RecoveryFlight"]

log = logging.getLogger(__name__)


@dataclass
class RecoveryFlight:
    """A recovered mission ready to fly: ``rec`` (of the unfinished mission ``u``), the
    transition text into RECOVERING, the event announcing it, the flight task's name and
    ``extra`` for the status's recovery record."""

    rec: Recovered | SwapRecovered
    u: dict[str, Any]
    transition: str
    event: str
    task_name: str
    extra: dict[str, Any] = field(default_factory=dict)


class MissionRecovery:
    """Recovery of an interrupted mission at start-up (see the module docstring)."""

    def __init__(self, cfg: ReconfleetConfig, ctx: MissionContext, out: MissionOutput, *,
                 plan_loader: PlanLoader, recovery_factory: RecoveryFactory,
                 mission_factory: MissionFactory) -> None:
        self.cfg = cfg
        self.ctx = ctx
        self.out = out
        self._plan_loader = plan_loader
        self._recovery_factory = recovery_factory
        self._mission_factory = mission_factory

    async def prepare(self) -> RecoveryFlight | None:
        """The unfinished mission to fly down, made ready; None when there is none (or recovery
        is off, or it cannot be recovered: said as ``_failed`` says)."""
        u = recoverable(self.ctx.unfinished) if self.cfg.daemon.recover_on_start else None
        if u is None:
            return None
        if await asyncio.to_thread(in_swap, u):  # between two sorties: continue it
            return await self._continue_in_swap(u)
        try:
            rec = await prepare_recovery(u, self.cfg, self._plan_loader, self._recovery_factory)
        except RecoveryFailed as err:
            self._failed(err)
            return None
        mid, run = rec.mission_id, rec.mission_log.recorder.run
        return RecoveryFlight(
            rec, u, f"recovering mission {mid} (interrupted in {u.get('state')}): "
            "reconnecting its vehicles; return or land",
            f"recovering mission {mid} as run {run}", "recovery flight")

    async def _continue_in_swap(self, u: dict[str, Any]) -> RecoveryFlight | None:
        try:
            rec = await prepare_swap_recovery(u, self.cfg, self._plan_loader,
                                              self._mission_factory)
        except RecoveryFailed as err:
            self._failed(err)
            return None
        mid, run, nxt = rec.mission_id, rec.mission_log.recorder.run, rec.record["next_sortie"]
        return RecoveryFlight(
            rec, u, f"continuing mission {mid} in SWAP before sortie {nxt}: reconnecting its "
            "vehicles", f"continuing mission {mid} in SWAP as run {run}", "swap recovery flight",
            {"next_sortie": nxt, "mission_clock_s": rec.record["mission_clock_s"]})

    def _failed(self, err: RecoveryFailed) -> None:
        """An unfinished mission that cannot be recovered: said in the log, status and events."""
        log.error("%s", err.reason)
        self.ctx.recovery = {"mission_id": err.mission_id, "active": False, "error": err.reason}
        self.ctx.last_error = err.reason
        self.out.event("recovery", err.reason, level="error", data={"mission_id": err.mission_id})

    def enter(self, flight: RecoveryFlight) -> None:
        """Make the recovered mission the daemon's (after MissionController's ``_begin``):
        enter RECOVERING with ``flight.transition``, announce ``flight.event``;
        ``flight.extra`` goes into the status's recovery record."""
        ctx, rec, u = self.ctx, flight.rec, flight.u
        mlog = rec.mission_log
        ctx.plan, ctx.plan_meta = rec.plan, plan_info(rec.plan, str(rec.plan_path))
        u["recovering"] = True
        ctx.recovery = {"mission_id": rec.mission_id, "active": True, "run": mlog.recorder.run,
                        "interrupted_state": u.get("state"),
                        "interrupted_mission_time_s": u.get("mission_time_s"), **flight.extra}
        self.out.transition(ctx.sm.event("recovering", flight.transition))
        self.out.event("recovery", flight.event, level="warning", data=dict(ctx.recovery))

    async def fly(self, fly: Callable[[MissionHandle, MissionLog], Awaitable[None]],
                  m: MissionHandle, mlog: MissionLog) -> None:
        """``fly(m, mlog)`` (MissionController's flight); then the recovery record is
        inactive and says whether the summary was written."""
        try:
            await fly(m, mlog)
        finally:
            if self.ctx.recovery is not None:
                self.ctx.recovery = {**self.ctx.recovery, "active": False,
                                     "finished": mlog.finished}

    def finished(self) -> None:
        """The recovered mission's summary is written: it is no longer unfinished."""
        ctx = self.ctx
        if ctx.recovery is not None and ctx.recovery.get("active"):
            ctx.unfinished = [u for u in ctx.unfinished if not u.get("recovering")]
            ctx.recovery = {**ctx.recovery, "active": False, "finished": True}
