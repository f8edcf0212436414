"""The daemon's part of re-planning when a vehicle drops out (issue 14, part 2).

- ``cmd/drop {"vehicle": "uav2"}``: the operator takes a vehicle out of the mission for good
  (``fleet.mission.fleet_mission.FleetMission.drop``); accepted while EXECUTING or PAUSED, the
  state does not
  change. The re-plan of the others is announced in events (``dropout``, ``replan_started``,
  ``replanned`` with the added time and the coverage reachable, or ``replan_failed``) and in
  ``status.snapshot.dropout``; ``cmd/return`` refuses it (every vehicle flies home).
- ``attach_replanner``: the re-planner a flown mission gets from the daemon: the fleet's
  ``LocalReplanner`` (fleet.mission.replanner) over the daemon's planning worker
  (``WorkerPlanningExecutor``, a ``fleet.mission.PlanningExecutor`` over
  daemon.service.workers.Worker: the planning process, or the inline worker of a daemon in
  virtual time; no planning run can be in progress while a mission flies). It prepares the
  plan's scene once when the flight starts (read from the plan file in the worker), re-plans
  with ``planner.mission.replan`` and, in a mission with sorties, re-splits the remaining
  sorties in SWAP (``planner.mission.replan_sorties``).
"""

from __future__ import annotations

import logging
from collections.abc import Awaitable, Callable
from typing import Any, TypeVar

from daemon.config import ReconfleetConfig
from daemon.errors import CommandRejected
from daemon.service.workers import Worker
from fleet import MissionHandle
from fleet.errors import FleetError
from fleet.mission import LocalReplanner
from planner.params import ReplanParams

log = logging.getLogger(__name__)
T = TypeVar("T")
APPLY_SPEC = "daemon.service.replan_ops:apply_in_worker"


def apply_in_worker(payload: dict[str, Any]) -> dict[str, Any]:
    """In the planning worker: ``fn(*args)`` of a ``WorkerPlanningExecutor.run``."""
    return {"result": payload["fn"](*payload["args"])}


class WorkerPlanningExecutor:
    """A ``fleet.mission.PlanningExecutor`` over the daemon's ``Worker``: ``fn`` (module-level,
    pickled by name into a worker process) runs there as a ``call`` job of at most
    ``timeout_s`` (past it the worker is stopped and the run raises ``PlanningFailed``; the
    inline worker does not enforce it). ``close()`` leaves the worker running: the daemon owns
    it."""

    def __init__(self, worker: Worker, timeout_s: float) -> None:
        self.worker = worker
        self.timeout_s = timeout_s

    def run(self, fn: Callable[..., T], *args: Any) -> Awaitable[T]:
        return self._run(fn, args)

    async def _run(self, fn: Callable[..., T], args: tuple[Any, ...]) -> T:
        out = await self.worker.call(APPLY_SPEC, {"fn": fn, "args": args}, self.timeout_s)
        result: T = out["result"]
        return result

    def close(self) -> None:
        """Nothing to release (the worker is the daemon's)."""


def attach_replanner(mission: MissionHandle, worker: Worker, plan_path: str,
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
