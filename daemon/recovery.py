"""Recovery of a crashed ground station: a daemon that starts and finds an unfinished mission
whose vehicles may be in the air takes them back (state RECOVERING, see daemon.state).

At start-up (``daemon.recover_on_start``, default on) the newest unfinished mission whose last
recorded state is one in which vehicles fly (``RECOVERABLE``) is recovered: its plan
(``plan.json``) and the fleet section of its config snapshot (``config.json``: the vehicles that
flew it) are read from the mission directory, the directory is continued as the next run
(daemon.persistence.MissionLog.reopen: appended records tagged with ``run``), and a
``fleet.recovery.RecoveryMission`` attaches to the vehicles without preflight or arming. The
state machine goes IDLE -> RECOVERING; each vehicle's state is in the status (``vehicles``) and
in the ``recovery`` block; ``return`` / ``land`` / ``abort`` bring them down, after which the
mission's summary is written (outcome, ``run``, ``recovered``) and it leaves ``unfinished``.
Other unfinished missions (none in the air when they stopped) are only listed, as before.

A mission that cannot be recovered (plan or config missing or unreadable) is reported with the
reason (event ``recovery``, status ``recovery.error``) and the daemon stays IDLE.

Also here: a resume that the fleet could not carry out after the command was accepted
(``resume_failed`` from fleet.recovery.rejoin_vehicles) puts the state back to PAUSED, so the
state never claims EXECUTING while the fleet holds.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable
from pathlib import Path
from typing import Any

from daemon.config import ReconfleetConfig
from daemon.mission_ops import plan_info
from daemon.persistence import MissionLog
from daemon.publishing import Publishing
from fleet.config import FleetConfig

log = logging.getLogger(__name__)
#: last recorded states (daemon state or fleet phase, lower case) in which vehicles may fly
RECOVERABLE = frozenset({"takeoff", "executing", "paused", "returning", "landing",
                         "recovering"})

RecoveryFactory = Callable[[Any, ReconfleetConfig, Any], Any]


def default_recovery_factory(plan: Any, cfg: ReconfleetConfig, recorder: Any) -> Any:
    from fleet.recovery import RecoveryMission

    return RecoveryMission(plan, cfg.fleet, cfg.flight, cfg.planner.safety, recorder)


def recoverable(unfinished: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The newest unfinished mission whose vehicles may still be in the air, or None."""
    cands = [u for u in unfinished if str(u.get("state") or "").lower() in RECOVERABLE]
    return max(cands, key=lambda u: Path(u["path"]).name) if cands else None


def mission_fleet(mdir: Path, current: ReconfleetConfig) -> ReconfleetConfig:
    """``current`` with the fleet section of the mission's config snapshot (the vehicles that
    flew it); tolerances and safety numbers stay those of the config in force."""
    snap = json.loads((mdir / "config.json").read_text(encoding="utf-8"))
    fleet = FleetConfig.model_validate(snap["config"]["fleet"])
    return current.model_copy(update={"fleet": fleet})


class RecoveryOps(Publishing):
    """Start-up recovery of an unfinished mission (see the module docstring)."""

    recovery: dict[str, Any] | None = None
    _recovery_factory: RecoveryFactory = staticmethod(default_recovery_factory)

    def status(self) -> dict[str, Any]:
        ml = self.mission_log
        if self.recovery is not None and self.recovery.get("active") and ml is not None \
                and ml.finished:  # summary written: no longer unfinished (report may follow)
            self.unfinished = [u for u in self.unfinished if not u.get("recovering")]
            self.recovery = {**self.recovery, "active": False, "finished": True}
        st = super().status()
        if self.recovery is not None:
            rec = dict(self.recovery)
            m = self.mission
            if rec.get("active") and m is not None and hasattr(m, "vehicles"):
                from fleet.recovery import vehicle_report

                rec["vehicles"] = {vid: vehicle_report(v) for vid, v in m.vehicles.items()}
            st["recovery"] = rec
        return st

    def _flight_event(self, ev: Any) -> None:
        super()._flight_event(ev)
        kind = str(getattr(ev, "kind", ""))
        if kind == "resume_failed":
            self._sm_event("paused", str(getattr(ev, "message", "resume failed")))

    async def _start_recovery(self) -> None:
        """Called once at start-up, inside the daemon's TaskGroup."""
        if not self.cfg.daemon.recover_on_start:
            return
        u = recoverable(self.unfinished)
        if u is None:
            return
        mdir = Path(u["path"])
        mid = mdir.name
        try:
            cfg = await asyncio.to_thread(mission_fleet, mdir, self.cfg)
            plan_path = mdir / "plan.json"
            plan = await asyncio.to_thread(self._plan_loader, str(plan_path))
            mlog = await asyncio.to_thread(MissionLog.reopen, mdir)
        except Exception as err:
            reason = f"cannot recover mission {mid}: {type(err).__name__}: {err}"
            log.error("%s", reason)
            self.recovery = {"mission_id": mid, "active": False, "error": reason}
            self.last_error = reason
            self._event("recovery", reason, level="error", data={"mission_id": mid})
            return
        try:
            mission = self._recovery_factory(plan, cfg, mlog.recorder)
        except Exception as err:
            mlog.close()
            reason = f"cannot recover mission {mid}: {err}"
            self.recovery = {"mission_id": mid, "active": False, "error": reason}
            self.last_error = reason
            self._event("recovery", reason, level="error", data={"mission_id": mid})
            return
        mlog.write_telemetry = False  # the FleetMission writes the telemetry records itself
        self.plan, self.plan_meta = plan, plan_info(plan, str(plan_path))
        self.mission_log, self.mission = mlog, mission
        self._last_phase = None
        u["recovering"] = True
        self.recovery = {"mission_id": mid, "active": True, "run": mlog.recorder.run,
                         "interrupted_state": u.get("state"),
                         "interrupted_mission_time_s": u.get("mission_time_s")}
        if hasattr(mission, "on_event"):
            mission.on_event.append(self._on_flight_event)
        self._sm_event("recovering", f"recovering mission {mid} (interrupted in "
                       f"{u.get('state')}): reconnecting its vehicles; return or land")
        self._event("recovery", f"recovering mission {mid} as run {mlog.recorder.run}",
                    level="warning", data=dict(self.recovery))
        self._flight_task = self._spawn(self._recovered_flight(mission, mlog, u),
                                        "recovery flight")

    async def _recovered_flight(self, m: Any, mlog: MissionLog, u: dict[str, Any]) -> None:
        try:
            await self._fly(m, mlog)
        finally:
            if mlog.finished:
                self.unfinished = [x for x in self.unfinished if x is not u]
            if self.recovery is not None:
                self.recovery = {**self.recovery, "active": False,
                                 "finished": mlog.finished}
