"""The daemon's part of re-planning when a vehicle drops out (issue 14, part 2).

- ``cmd/drop {"vehicle": "uav2"}``: the operator takes a vehicle out of the mission for good
  (``fleet.mission.fleet_mission.FleetMission.drop``); accepted while EXECUTING or PAUSED, the
  state does not
  change. The re-plan of the others is announced in events (``dropout``, ``replan_started``,
  ``replanned`` with the added time and the coverage reachable, or ``replan_failed``) and in
  ``status.snapshot.dropout``; ``cmd/return`` refuses it (every vehicle flies home).
- ``WorkerReplanner``: the re-planner a flown mission gets from the daemon. It runs in the
  daemon's planning worker process (``daemon.service.planning.PlanningWorker.call``; no planning
  run can
  be in progress while a mission flies): ``prepare_in_worker`` prepares the plan's scene once
  when the flight starts (kept in the worker), ``replan_in_worker`` runs ``planner.mission.replan``
  and, in a mission with sorties, ``resplit_in_worker`` the re-split of the remaining sorties in
  SWAP (``planner.mission.replan_sorties``).
"""

from __future__ import annotations

import logging
from typing import Any

from daemon.errors import CommandRejected
from daemon.service.workers import Worker
from fleet import MissionHandle
from fleet.errors import FleetError
from planner.params import ReplanParams

log = logging.getLogger(__name__)
_cache: dict[str, Any] = {}  # in the worker process: plan path -> (prepared scene, base)


def _prep_for(plan_path: str) -> tuple[Any, Any]:
    """(prepared scene, ``planner.mission.replan_base.ReplanBase``) of a plan file, made once
    per worker."""
    got = _cache.get(plan_path)
    if got is None:
        from planner.io import read_plan
        from planner.mission import ReplanBase, prepare
        from planner.yardstick import plan_params, scene_of_plan

        plan = read_plan(plan_path)
        params = plan_params(plan)
        _cache.clear()  # one flown plan at a time
        prep = prepare(scene_of_plan(plan, params), params)
        got = _cache[plan_path] = (prep, ReplanBase.build(plan, prep))
    return got


def prepare_in_worker(payload: dict[str, Any]) -> dict[str, Any]:
    """In the planning worker: prepare the flown plan's scene (``plan_path``) once."""
    from planner.mission import warm_imports

    warm_imports()
    _prep_for(str(payload["plan_path"]))
    return {"prepared": str(payload["plan_path"])}


def replan_in_worker(payload: dict[str, Any]) -> dict[str, Any]:
    """In the planning worker: one re-plan (``request`` as fleet.mission.dropout builds it)."""
    from planner.mission.replan import replan

    req = payload["request"]
    prep, base = _prep_for(str(payload["plan_path"]))
    res = replan(req["plan"], prep, req["done"], req["states"], req["t_splice_s"],
                 req["dropped"], req["keepouts"], payload["params"], base=base)
    return {"result": res}


def resplit_in_worker(payload: dict[str, Any]) -> dict[str, Any]:
    """In the planning worker: the re-split of a sortie mission's remaining sorties after a
    dropout (``request`` as fleet.mission.sortie_dropout builds it)."""
    from planner.mission import prepared_context, replan_sorties
    from planner.yardstick import plan_params

    req = payload["request"]
    prep, _ = _prep_for(str(payload["plan_path"]))
    ctx = prepared_context(prep, plan_params(req["plan"]))
    return {"result": replan_sorties(req["plan"], req["dropped"], req["next_sortie"],
                                     req["from_s"], ctx, req["keepouts"])}


class WorkerReplanner:
    """``fleet.mission.dropout.Replanner`` over the daemon's planning worker."""

    def __init__(self, worker: Worker, plan_path: str, timeout_s: float,
                 rp: ReplanParams | None = None) -> None:
        self.worker = worker
        self.plan_path = plan_path
        self.timeout_s = timeout_s
        self.rp = rp or ReplanParams()

    async def warm(self) -> None:
        """Prepare the scene in the worker (at flight start; a failure is only logged: the
        re-plan itself prepares again and reports what fails)."""
        try:
            await self.worker.call("daemon.service.replan_ops:prepare_in_worker",
                                   {"plan_path": self.plan_path}, self.timeout_s)
        except Exception as err:  # reported when a re-plan is needed
            log.warning("re-planner warm-up failed: %s", err)

    async def __call__(self, request: dict[str, Any]) -> Any:
        out = await self.worker.call("daemon.service.replan_ops:replan_in_worker",
                                     {"plan_path": self.plan_path, "request": request,
                                      "params": request.get("params") or self.rp},
                                     self.timeout_s)
        return out["result"]

    async def resplit(self, request: dict[str, Any]) -> Any:
        """The re-split of the remaining sorties in SWAP (fleet.mission.sortie_dropout)."""
        out = await self.worker.call("daemon.service.replan_ops:resplit_in_worker",
                                     {"plan_path": self.plan_path, "request": request},
                                     self.timeout_s)
        return out["result"]


def attach_replanner(mission: MissionHandle, worker: Worker, plan_path: str,
                     cfg: Any) -> WorkerReplanner | None:
    """Give a flown mission the worker's re-planner when the config enables dropouts (returned;
    None: dropouts off)."""
    fl = cfg.flight
    if fl.dropout_link_timeout_s is None and not fl.dropout_on_takeover:
        return None
    mission.replanner = WorkerReplanner(worker, plan_path, fl.replan_timeout_s)
    return mission.replanner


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
