"""The daemon's flight operations: ``MissionController`` starts, commands, follows and ends
missions (and recovers an interrupted one at start-up). It writes the ``MissionContext`` and
tells the outside world through a ``MissionOutput`` (daemon.service.publishing.Publisher).

- ``start``: the plan check (daemon.service.flight_gate: refused with every reason, nothing
  written or connected), then the mission directory (daemon.service.persistence.MissionLog over
  fleet.mission.records), a ``fleet.mission.fleet_mission.FleetMission`` flown by
  ``daemon.service.fly_runner.fly_mission`` (connect, preflight, run) in the flight task.
- ``pause``/``resume`` are synchronous on the FleetMission; ``abort``/``return``/``land`` are
  awaited in their own tasks (they return once the fleet switched phase). A resume lifts only
  the pause it names (``pause_id``).
- The state machine follows the fleet's phase changes (``follow_phase``) and flight events
  (daemon.service.fleet_follow.FleetFollower).
- At the end of a flight: summary.json first (daemon.service.fly_runner.flight_summary), then the
  final state, then the report; the mission log is closed when the flight task ends, after
  all of them, so events.jsonl holds the ``summary`` event, the final state change and the
  report's event (daemon.service.persistence). An internal error of the daemon meanwhile
  (``fail``, daemon.service.failure) makes it end FAILED, named in the summary.
- Recovery (daemon.service.recovery_ops.MissionRecovery over daemon.service.recovery): an
  interrupted mission whose vehicles may fly is attached again (state RECOVERING) and flown down
  the same way.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from collections.abc import Awaitable, Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected, DaemonError
from daemon.service.fleet_backend import FleetBackend
from daemon.service.fleet_follow import FleetFollower
from daemon.service.flight_gate import gate_for_start
from daemon.service.fly_runner import FlyOutcome, flight_summary, fly_mission
from daemon.service.mission_context import MissionContext, MissionFactory, MissionOutput, Spawn
from daemon.service.persistence import MissionLog
from daemon.service.planning_ops import BUILTIN_SCENES, PlanLoader
from daemon.service.recovery import RecoveryFactory, default_recovery_factory
from daemon.service.recovery_ops import MissionRecovery
from daemon.service.state import MissionState
from daemon.service.workers import Worker
from daemon.wire.commands import ResumeCommand, StartCommand
from fleet.errors import FleetError

if TYPE_CHECKING:
    from fleet import MissionHandle
    from fleet.mission import FleetMission, MissionRecorder
    from planner.io import Plan

__all__ = ["BUILTIN_SCENES", "MissionController", "default_mission_factory"]

log = logging.getLogger(__name__)
S = MissionState


def default_mission_factory(plan: Plan, cfg: ReconfleetConfig,
                            recorder: MissionRecorder) -> FleetMission:
    """The FleetMission over MAVSDK (daemon.service.fleet_backend.FleetBackend's default)."""
    return FleetBackend().mission(plan, cfg, recorder)


class MissionController:
    """Flight operations of the daemon (see the module docstring)."""

    def __init__(self, cfg: ReconfleetConfig, ctx: MissionContext, out: MissionOutput,
                 worker: Worker, spawn: Spawn, missions_dir: Path, *,
                 mission_factory: MissionFactory = default_mission_factory,
                 recovery_factory: RecoveryFactory = default_recovery_factory,
                 plan_loader: PlanLoader) -> None:
        self.cfg = cfg
        self.ctx = ctx
        self.out = out
        self._worker = worker  # the plan check runs in the planning worker
        self._spawn = spawn
        self._missions_dir = missions_dir
        self._mission_factory = mission_factory
        self._follower = FleetFollower(ctx, out, self.flight_running)
        self._recovery = MissionRecovery(cfg, ctx, out, plan_loader=plan_loader,
                                         recovery_factory=recovery_factory,
                                         mission_factory=mission_factory)
        self.flight_task: asyncio.Task[None] | None = None
        self._failure: str | None = None  # an internal error during the flight (``fail``)

    def flight_running(self) -> bool:
        return self.flight_task is not None and not self.flight_task.done()

    def fail(self, text: str, info: dict[str, Any]) -> None:
        """An internal error of the daemon during this flight (daemon.service.failure): the
        flight, however it ends, ends FAILED, its summary says ``text`` (``error``) and
        ``info`` (``daemon_error``). Nothing for a flight that already ended."""
        ml = self.ctx.mission_log
        if not self.flight_running() or ml is None or ml.finished or self._failure:
            return
        self._failure = text
        ml.summary_extra["daemon_error"] = dict(info)

    def _begin(self, mission: MissionHandle, mlog: MissionLog) -> None:
        self.ctx.mission_log, self.ctx.mission = mlog, mission
        self._failure = None
        self._follower.attach(mission)

    # ---- start ----------------------------------------------------------------------------
    async def start(self, cmd: StartCommand | None = None) -> dict[str, Any]:
        ctx, cfg = self.ctx, self.cfg
        state = ctx.sm.state.value
        plan, meta = ctx.plan, ctx.plan_meta
        if plan is None or meta is None:
            raise CommandRejected("start", "no plan loaded", state)
        if meta["n_vehicles"] > len(ctx.vehicle_ids):
            raise CommandRejected("start", "the plan has more vehicles than the fleet", state)
        check = await gate_for_start(self._worker, plan, meta["path"], cfg,
                                     bool(cmd is not None and cmd.accept_incomplete),
                                     cfg.daemon.plan_timeout_s)
        meta["check"] = check.to_dict()
        if not check.ok:
            raise CommandRejected("start", "plan refused: " + "; ".join(check.reasons), state)
        for note in check.notes:
            self.out.event("plan_check", note, level="warning", record=False)
        try:
            mlog = await asyncio.to_thread(
                MissionLog.create, self._missions_dir, cfg.fleet_id,
                {"config": cfg.redacted(), "plan_path": meta["path"],
                 "plan_check": check.to_dict()}, meta["path"], plan)
        except (OSError, FleetError) as err:
            raise CommandRejected("start", f"cannot create the mission directory: {err}",
                                  state) from err
        await self.close_mission()
        try:
            mission = self._mission_factory(plan, cfg, mlog.recorder)
        except Exception as err:
            mlog.close()
            raise CommandRejected("start", f"cannot set up the flight: {err}", state) from err
        mlog.write_telemetry = False  # FleetMission writes the 10 Hz telemetry log itself
        ctx.last_error = None
        self._begin(mission, mlog)
        from daemon.service.replan_ops import attach_replanner

        replanner = attach_replanner(mission, self._worker, meta["path"], cfg)
        if replanner is not None:
            self._spawn(replanner.warm(), "re-planner warm-up")
        self.out.transition(ctx.sm.command("start", "mission started"))
        self.flight_task = self._spawn(self._fly(mission, mlog), "flight")
        return {"mission_id": mlog.directory.name, "mission_dir": str(mlog.directory)}

    # ---- flight commands ------------------------------------------------------------------
    def check_resume(self, cmd: ResumeCommand) -> None:
        """A resume lifts only the pause it names: one sent before a newer pause (a safety
        pause, another operator's) cannot lift that one."""
        cur, why, state = self.ctx.pause_id, self.ctx.pause_reason, self.ctx.sm.state.value
        if cmd.pause_id is None:
            raise CommandRejected("resume", f"name the pause this answers: pause_id {cur} "
                                  f"({why}) from the status", state)
        if cmd.pause_id != cur:
            raise CommandRejected("resume", f"answers pause {cmd.pause_id}, but the fleet is "
                                  f"held by pause {cur} ({why}): check the status and resume "
                                  "that one", state)

    async def command(self, verb: str, reason: str) -> None:
        """pause/resume (sync) or abort/return/land (awaited in their own task)."""
        m, sm = self.ctx.mission, self.ctx.sm
        st = sm.state.value
        if m is None or not self.flight_running():
            raise CommandRejected(verb, "no flight in progress", st)
        if verb == "abort" and sm.state is S.PREFLIGHT:
            self.out.transition(sm.command("abort", reason))
            assert self.flight_task is not None
            self.flight_task.cancel()
            return
        if verb in ("pause", "resume"):
            target = sm.check(verb)
            try:
                (m.pause if verb == "pause" else m.resume)()
            except (FleetError, DaemonError, ValueError, RuntimeError) as err:
                raise CommandRejected(verb, f"fleet refused: {err}", st) from err
            # The fleet's phase event may already have moved the state machine there.
            if sm.state is not target:
                self.out.transition(sm.command(verb, reason))
            return
        fn: Callable[[], Awaitable[None]] = {"abort": m.abort, "return": m.return_home,
                                             "land": m.land}[verb]
        self.out.transition(sm.command(verb, reason))

        async def act() -> None:
            try:
                await fn()
            except (FleetError, DaemonError) as err:
                self.out.event("flight", f"{verb} failed: {err}", level="error")

        self._spawn(act(), f"{verb} action")

    def pause_for_shutdown(self) -> None:
        m = self.ctx.mission
        if m is not None:
            with contextlib.suppress(Exception):
                m.pause()

    # ---- following the fleet (daemon.service.fleet_follow) ------------------------------
    def follow_phase(self, phase: str | None) -> None:
        """Follow the fleet's phase changes (``FleetFollower.follow_phase``)."""
        self._follower.follow_phase(phase)

    # ---- the flight -----------------------------------------------------------------------
    async def _fly(self, m: MissionHandle, mlog: MissionLog) -> None:
        """``fly_mission``; then the summary (atomic), the final state, the report; the
        mission log is closed last (also when cancelled), so all of them are recorded."""
        try:
            await fly_mission(m, lambda outcome: self._finish(m, mlog, outcome))
            # Reached only when the flight was not cancelled: the report (report.png/html)
            # comes after the final state, so LANDED is shown as soon as it is true.
            if self.cfg.daemon.mission_report:
                await self._write_report(mlog.directory)
        finally:
            mlog.close()

    async def _finish(self, m: MissionHandle, mlog: MissionLog, outcome: FlyOutcome) -> None:
        ctx = self.ctx
        if outcome.error is not None and not outcome.cancelled:
            self.out.event("flight", f"flight failed: {outcome.error_text}", level="error")
        ev = outcome.outcome()  # the state machine's event; the summary's outcome says aborting
        reason = {"landed": "fleet landed"}.get(ev) or outcome.error_text or ev
        if ev == "failed":
            ctx.last_error = outcome.error_text
        summary = flight_summary(m, outcome, mission_id=mlog.directory.name,
                                 aborting=ctx.sm.aborting)
        if self._failure is not None:  # the daemon failed meanwhile (daemon.service.failure)
            ev, reason = "failed", self._failure
            ctx.last_error = self._failure
            summary.update(outcome="failed", final_state="FAILED", error="; ".join(
                x for x in (self._failure, summary.get("error")) if x))
        final = ctx.sm.after(ev)
        if final is not None:  # state.json ends on the terminal state, not a periodic write's
            await self.out.write_final_state(final.value)
        try:
            full = mlog.finish(summary)
            self.out.event("summary", f"mission {mlog.directory.name} {summary['outcome']}",
                           data={k: full.get(k) for k in ("flown_length_m", "jerk_energy",
                                                          "min_separation_m", "outcome")})
        except OSError as err:
            log.error("cannot write the mission summary: %s", err)
        if mlog.finished:
            self._recovery.finished()
        # summary first, then the final state: a client that sees LANDED/ABORTED/FAILED
        # finds the summary on disk. The vehicles stay connected (telemetry and liveliness
        # go on) until the next mission or the daemon's exit closes them.
        self.out.transition(ctx.sm.event(ev, reason))
        if ev == "failed":
            await self._release_if_grounded(m)

    async def _write_report(self, directory: Path) -> None:
        from daemon.reports import build_report

        try:
            png = await asyncio.to_thread(build_report, directory)
        except Exception as err:  # a report never fails a landed mission
            log.warning("mission report failed: %s", err)
            self.out.event("report", f"mission report failed: {err}", level="warning")
            return
        self.out.event("report", f"report {png}", data={"path": str(png)})

    async def _release_if_grounded(self, m: MissionHandle) -> None:
        """After a failed mission with no vehicle armed or in the air, release the vehicle
        connections now (their UDP ports, e.g. 14540-14542, stayed bound until the next
        mission otherwise, so no other ground tool could reach the vehicles). A vehicle still
        armed or airborne keeps its connection: its telemetry is still needed."""
        if not m.fleet_snapshot().all_on_ground:
            return
        if self.ctx.mission is m:
            await self.close_mission()
            self.out.event("flight", "vehicle connections released after the failed mission")

    async def close_mission(self) -> None:
        """Release the last mission's vehicle connections (MAVSDK) and liveliness tokens."""
        m, self.ctx.mission = self.ctx.mission, None
        if m is None:
            return
        await self.out.release_vehicles()
        with contextlib.suppress(Exception):
            await m.close()

    # ---- recovery (daemon.service.recovery_ops) ------------------------------------------
    async def start_recovery(self) -> None:
        """Called once at start-up, inside the daemon's TaskGroup: the interrupted mission to
        fly down, if any, becomes the daemon's (state RECOVERING) and flies."""
        flight = await self._recovery.prepare()
        if flight is None:
            return
        m, mlog = flight.rec.mission, flight.rec.mission_log
        self._begin(m, mlog)
        self._recovery.enter(flight)
        self.flight_task = self._spawn(self._recovery.fly(self._fly, m, mlog), flight.task_name)
