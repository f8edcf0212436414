"""Recovery of a mission interrupted between two sorties (issue 14: a daemon killed in SWAP).

A daemon that starts and finds an unfinished mission whose last recorded state is SWAP (every
vehicle was disarmed on the ground, waiting for the battery swap; or the return before it with
the sortie record already written, ``in_swap``) continues it instead of
attaching a RecoveryMission (daemon.service.recovery, for vehicles that may fly): the mission's
plan (``plan.json``), the fleet section of its config snapshot, the sortie record
(``sorties.json``, fleet.mission.sortie_resume: next sortie, mission clock, figures) and the
capture manifest (``captures.json``) are read, the directory is continued as the next run
(daemon.service.persistence.MissionLog.reopen), and a fresh FleetMission of the same plan is made
to start in SWAP (``fleet.mission.sortie_resume.resume_in_swap``): mission clock and manifest
numbering go on from where they were. The state machine goes IDLE -> RECOVERING (while the
vehicles connect) -> SWAP; ``resume`` / ``next_sortie`` fly the next sortie after the preflight,
``land`` / ``abort`` end the mission there, as in any SWAP.

This module reads and prepares (``prepare_swap_recovery``); daemon.service.mission_ops flies it.
A record that is missing or does not fit the plan is a ``RecoveryFailed`` with the reason.
"""

from __future__ import annotations

import asyncio
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.service.mission_context import MissionFactory
from daemon.service.persistence import MissionLog
from daemon.service.recovery import PlanLoader, RecoveryFailed, mission_fleet

log = logging.getLogger(__name__)

if TYPE_CHECKING:
    from fleet.mission import FleetMission
    from planner.io import Plan

#: the last recorded state (lower case) of a mission recovered here
SWAP_STATE = "swap"
#: the state before SWAP (see ``in_swap``)
RETURNING_STATE = "returning"


def in_swap(u: dict[str, Any]) -> bool:
    """Was the unfinished mission ``u`` (daemon.service.persistence.unfinished_missions) in
    SWAP when it stopped? Its last recorded state is SWAP, or it is the return of sortie k
    (``sortie`` in state.json) and ``sorties.json`` was written for sortie k + 1: the fleet
    entered SWAP (every vehicle landed and disarmed, fleet.mission.sorties._swap writes the
    record only then) and the daemon stopped before its SWAP reached state.json (the two files
    are written by different threads, so either can be the last one on disk). Reads a file:
    call it off the event loop."""
    from fleet.errors import FleetError
    from fleet.mission import read_swap

    state = str(u.get("state") or "").lower()
    if state == SWAP_STATE:
        return True
    sortie = u.get("sortie")
    if state != RETURNING_STATE or isinstance(sortie, bool) or not isinstance(sortie, int):
        return False
    try:
        rec = read_swap(u["path"])
    except FleetError:
        return False
    if rec["next_sortie"] != sortie + 1:
        return False
    log.warning("mission %s: last recorded state RETURNING of sortie %d, and its sorties.json "
                "was written for sortie %d: it stopped in SWAP", u.get("mission_id"), sortie,
                sortie + 1)
    return True


@dataclass(frozen=True)
class SwapRecovered:
    """An interrupted sortie mission made ready to continue in SWAP."""

    mission_id: str
    plan: Plan
    plan_path: Path
    mission_log: MissionLog
    mission: FleetMission
    record: dict[str, Any]


async def prepare_swap_recovery(u: dict[str, Any], cfg: ReconfleetConfig,
                                plan_loader: PlanLoader, factory: MissionFactory
                                ) -> SwapRecovered:
    """Read the mission ``u`` and set up its FleetMission in SWAP; ``RecoveryFailed`` with the
    reason (nothing left open)."""
    from fleet.mission import read_swap, resume_in_swap

    mdir = Path(u["path"])
    mid = mdir.name
    try:
        mcfg = await asyncio.to_thread(mission_fleet, mdir, cfg)
        plan_path = mdir / "plan.json"
        plan = await asyncio.to_thread(plan_loader, str(plan_path))
        record = await asyncio.to_thread(read_swap, mdir)
        mlog = await asyncio.to_thread(MissionLog.reopen, mdir)
    except Exception as err:
        raise RecoveryFailed(mid, f"cannot continue mission {mid} in SWAP: "
                             f"{type(err).__name__}: {err}") from err
    try:
        mission = factory(plan, mcfg, mlog.recorder)
        resume_in_swap(mission, record, mlog.recorder.captures)
    except Exception as err:
        mlog.close()
        raise RecoveryFailed(mid, f"cannot continue mission {mid} in SWAP: {err}") from err
    mlog.write_telemetry = False  # the FleetMission writes the telemetry records itself
    return SwapRecovered(mid, plan, plan_path, mlog, mission, record)


__all__ = ["SWAP_STATE", "SwapRecovered", "in_swap", "prepare_swap_recovery"]
