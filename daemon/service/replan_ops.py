"""The daemon's part of re-planning when a vehicle drops out (issue 14, part 2).

- ``cmd/drop {"vehicle": "uav2"}``: the operator takes a vehicle out of the mission for good
  (``fleet.mission.fleet_mission.FleetMission.drop``); accepted while EXECUTING or PAUSED, the
  state does not
  change. The re-plan of the others is announced in events (``dropout``, ``replan_started``,
  ``replanned`` with the added time and the coverage reachable, or ``replan_failed``) and in
  ``status.snapshot.dropout``; ``cmd/return`` refuses it (every vehicle flies home).
- ``attach_replanner``: the re-planner a flown mission gets from the daemon: the fleet's
  ``LocalReplanner`` (fleet.mission.replanner) over the daemon's planning worker process
  (``daemon.service.planning.WorkerPlanningExecutor``; no planning run can be in progress while
  a mission flies). It prepares the plan's scene once when the flight starts (read from the plan
  file in the worker), re-plans with ``planner.mission.replan`` and, in a mission with sorties,
  re-splits the remaining sorties in SWAP (``planner.mission.replan_sorties``).
"""

from __future__ import annotations

import logging
from typing import Any

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.service.planning import PlanningWorker, WorkerPlanningExecutor
from fleet import MissionHandle
from fleet.errors import FleetError
from fleet.mission import LocalReplanner
from planner.params import ReplanParams

log = logging.getLogger(__name__)


def attach_replanner(mission: MissionHandle, worker: PlanningWorker, plan_path: str,
                     cfg: ReconfleetConfig, rp: ReplanParams | None = None
                     ) -> LocalReplanner | None:
    """Give a flown mission the worker's re-planner when the config enables dropouts (returned;
    None: dropouts off). ``rp``: its ReplanParams (default ReplanParams())."""
    fl = cfg.flight
    if fl.dropout_link_timeout_s is None and not fl.dropout_on_takeover:
        return None
    rep = LocalReplanner(plan_path, rp, executor=WorkerPlanningExecutor(worker,
                                                                         fl.replan_timeout_s))
    mission.replanner = rep
    return rep


def drop_command(mission: MissionHandle | None, vehicle: str, reason: str,
                 state: str) -> dict[str, Any]:
    """``cmd/drop``: raises CommandRejected naming why the fleet refused."""
    if mission is None:
        raise CommandRejected("drop", "no flight in progress", state)
    try:
        mission.drop(vehicle, reason)
    except FleetError as err:
        raise CommandRejected("drop", f"fleet refused: {err}", state) from err
    return {"vehicle": vehicle, "replanner": mission.replanner is not None}
