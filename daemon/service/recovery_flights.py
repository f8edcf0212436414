"""The daemon's flights of interrupted missions, started once at start-up.

daemon.service.recovery (and swap_recovery, for a mission interrupted between two sorties)
read and prepare an unfinished mission; ``RecoveryFlights`` flies it: the mission becomes the
daemon's, the state machine enters RECOVERING, the ``recovery`` record of the status says which
mission, from which state and run, and the flight then ends the way every flight ends
(``MissionController._fly``: summary, final state, report). Once its summary is written the
mission is no longer unfinished (``_recovery_finished``). A mission that cannot be recovered is
named in the log, the status (``recovery.error``, ``last_error``) and the events.

``RecoveryFlights`` is that part of ``daemon.service.mission_ops.MissionController`` (a
mixin: the controller sets the attributes below and owns the flight task).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.service.mission_context import MissionContext, MissionOutput, Spawn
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
    from fleet.mission import FleetMission, MissionRecorder
    from planner.io import Plan

log = logging.getLogger(__name__)


class RecoveryFlights:
    """Recovering an interrupted mission at start-up (see the module docstring)."""

    cfg: ReconfleetConfig
    ctx: MissionContext
    out: MissionOutput
    flight_task: asyncio.Task[None] | None
    _spawn: Spawn
    _plan_loader: PlanLoader
    _recovery_factory: RecoveryFactory
    _mission_factory: Callable[[Plan, ReconfleetConfig, MissionRecorder], FleetMission]
    # the controller's: make ``mission`` the daemon's; fly it down and record its end
    _begin: Callable[[MissionHandle, MissionLog], None]
    _fly: Callable[[MissionHandle, MissionLog], Coroutine[Any, Any, None]]

    async def start_recovery(self) -> None:
        """Called once at start-up, inside the daemon's TaskGroup (daemon.service.recovery)."""
        u = recoverable(self.ctx.unfinished) if self.cfg.daemon.recover_on_start else None
        if u is None:
            return
        if in_swap(u):  # between two sorties: continue it (daemon.service.swap_recovery)
            await self._continue_in_swap(u)
            return
        try:
            rec = await prepare_recovery(u, self.cfg, self._plan_loader, self._recovery_factory)
        except RecoveryFailed as err:
            self._recovery_failed(err)
            return
        mid, run = rec.mission_id, rec.mission_log.recorder.run
        self._fly_recovered(
            rec, u, {}, f"recovering mission {mid} (interrupted in {u.get('state')}): "
            "reconnecting its vehicles; return or land",
            f"recovering mission {mid} as run {run}", "recovery flight")

    async def _continue_in_swap(self, u: dict[str, Any]) -> None:
        try:
            rec = await prepare_swap_recovery(u, self.cfg, self._plan_loader,
                                              self._mission_factory)
        except RecoveryFailed as err:
            self._recovery_failed(err)
            return
        mid, run, nxt = rec.mission_id, rec.mission_log.recorder.run, rec.record["next_sortie"]
        self._fly_recovered(
            rec, u, {"next_sortie": nxt, "mission_clock_s": rec.record["mission_clock_s"]},
            f"continuing mission {mid} in SWAP before sortie {nxt}: reconnecting its vehicles",
            f"continuing mission {mid} in SWAP as run {run}", "swap recovery flight")

    def _recovery_failed(self, err: RecoveryFailed) -> None:
        """An unfinished mission that cannot be recovered: said in the log, status and events."""
        log.error("%s", err.reason)
        self.ctx.recovery = {"mission_id": err.mission_id, "active": False, "error": err.reason}
        self.ctx.last_error = err.reason
        self.out.event("recovery", err.reason, level="error", data={"mission_id": err.mission_id})

    def _fly_recovered(self, rec: Recovered | SwapRecovered, u: dict[str, Any],
                       extra: dict[str, Any], transition: str, event: str,
                       task_name: str) -> None:
        """Make ``rec`` (of the unfinished mission ``u``) the daemon's mission, enter RECOVERING
        with ``transition``, announce ``event`` and fly it in ``task_name``; ``extra`` goes
        into the status's recovery record."""
        ctx, mlog = self.ctx, rec.mission_log
        ctx.plan, ctx.plan_meta = rec.plan, plan_info(rec.plan, str(rec.plan_path))
        self._begin(rec.mission, mlog)
        u["recovering"] = True
        ctx.recovery = {"mission_id": rec.mission_id, "active": True, "run": mlog.recorder.run,
                        "interrupted_state": u.get("state"),
                        "interrupted_mission_time_s": u.get("mission_time_s"), **extra}
        self.out.transition(ctx.sm.event("recovering", transition))
        self.out.event("recovery", event, level="warning", data=dict(ctx.recovery))
        self.flight_task = self._spawn(self._recovered_flight(rec.mission, mlog), task_name)

    async def _recovered_flight(self, m: MissionHandle, mlog: MissionLog) -> None:
        try:
            await self._fly(m, mlog)
        finally:
            if self.ctx.recovery is not None:
                self.ctx.recovery = {**self.ctx.recovery, "active": False,
                                     "finished": mlog.finished}

    def _recovery_finished(self) -> None:
        """The recovered mission's summary is written: it is no longer unfinished."""
        ctx = self.ctx
        if ctx.recovery is not None and ctx.recovery.get("active"):
            ctx.unfinished = [u for u in ctx.unfinished if not u.get("recovering")]
            ctx.recovery = {**ctx.recovery, "active": False, "finished": True}
