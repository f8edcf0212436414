"""Recovery of a crashed ground station: a daemon that starts and finds an unfinished mission
whose vehicles may be in the air takes them back (state RECOVERING, see daemon.service.state).

At start-up (``daemon.recover_on_start``, default on) the newest unfinished mission whose last
recorded state is one in which vehicles fly (``RECOVERABLE``) is recovered: its plan
(``plan.json``) and the fleet section of its config snapshot (``config.json``: the vehicles that
flew it) are read from the mission directory, the directory is continued as the next run
(daemon.service.persistence.MissionLog.reopen: appended records tagged with ``run``), and a
``fleet.mission.recovery.RecoveryMission`` attaches to the vehicles without preflight or arming. The
state machine goes IDLE -> RECOVERING; each vehicle's state is in the status (``vehicles``) and
in the ``recovery`` block; ``return`` / ``land`` / ``abort`` bring them down, after which the
mission's summary is written (outcome, ``run``, ``recovered``) and it leaves ``unfinished``.
Other unfinished missions (none in the air when they stopped) are only listed, as before.

A mission that cannot be recovered (plan or config missing or unreadable) is reported with the
reason (event ``recovery``, status ``recovery.error``) and the daemon stays IDLE.

This module reads and prepares (``prepare_recovery``); daemon.service.mission_ops.MissionController
flies it. A resume that the fleet could not carry out after the command was accepted
(``resume_failed`` from fleet.mission.recovery.rejoin_vehicles) puts the state back to PAUSED
there, so
the state never claims EXECUTING while the fleet holds.
"""

from __future__ import annotations

import asyncio
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.errors import DaemonError
from daemon.service.persistence import MissionLog
from fleet.link import FleetConfig

if TYPE_CHECKING:
    from fleet.mission import MissionRecorder, RecoveryMission
    from planner.io import Plan

log = logging.getLogger(__name__)
#: last recorded states (daemon state or fleet phase, lower case) in which vehicles may fly
RECOVERABLE = frozenset({"takeoff", "executing", "paused", "returning", "landing",
                         "recovering", "swap"})  # swap: daemon.service.swap_recovery

RecoveryFactory = Callable[["Plan", ReconfleetConfig, "MissionRecorder"], "RecoveryMission"]
PlanLoader = Callable[[str], "Plan"]


def default_recovery_factory(plan: Plan, cfg: ReconfleetConfig,
                             recorder: MissionRecorder) -> RecoveryMission:
    """The RecoveryMission over MAVSDK (daemon.service.fleet_backend.FleetBackend's default)."""
    from daemon.service.fleet_backend import FleetBackend

    return FleetBackend().recovery(plan, cfg, recorder)


class RecoveryFailed(DaemonError):
    """An unfinished mission that cannot be recovered; ``mission_id`` and ``reason``."""

    def __init__(self, mission_id: str, reason: str) -> None:
        super().__init__(reason)
        self.mission_id = mission_id
        self.reason = reason


@dataclass(frozen=True)
class Recovered:
    """An interrupted mission made ready to fly again: its plan (read from ``plan_path``), the
    reopened mission directory and the RecoveryMission attached to nothing yet."""

    mission_id: str
    plan: Plan
    plan_path: Path
    mission_log: MissionLog
    mission: RecoveryMission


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


async def prepare_recovery(u: dict[str, Any], cfg: ReconfleetConfig, plan_loader: PlanLoader,
                           factory: RecoveryFactory) -> Recovered:
    """Read the unfinished mission ``u`` (from daemon.service.persistence.unfinished_missions) and
    set
    up its RecoveryMission; raises ``RecoveryFailed`` with the reason, nothing left open."""
    mdir = Path(u["path"])
    mid = mdir.name
    try:
        mcfg = await asyncio.to_thread(mission_fleet, mdir, cfg)
        plan_path = mdir / "plan.json"
        plan = await asyncio.to_thread(plan_loader, str(plan_path))
        mlog = await asyncio.to_thread(MissionLog.reopen, mdir)
    except Exception as err:
        raise RecoveryFailed(mid, f"cannot recover mission {mid}: {type(err).__name__}: "
                             f"{err}") from err
    try:
        mission = factory(plan, mcfg, mlog.recorder)
    except Exception as err:
        mlog.close()
        raise RecoveryFailed(mid, f"cannot recover mission {mid}: {err}") from err
    mlog.write_telemetry = False  # the FleetMission writes the telemetry records itself
    return Recovered(mid, plan, plan_path, mlog, mission)
