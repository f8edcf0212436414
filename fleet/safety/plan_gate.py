"""The gate before anything arms: is this plan flyable on this fleet under this config?

``gate_plan`` is the one function ``reconfleet fly`` and the daemon's ``start`` call before they
connect to a vehicle: it pairs the plan's vehicles with the configured ones
(``fleet.mission.types.match_vehicles``) and runs ``planner.mission.flyable.check_flyable`` with the
config's safety numbers and limits, the configured launch points (tolerance
``FlightTolerances.home_tolerance_m``) and the operator's ``accept_incomplete``. The caller
refuses on ``FlyCheck.reasons`` (``raise_if_refused``) and shows ``notes``.

``gate_in_worker`` is the same call on plain data, for the daemon's planning process (the
planner's scene code stays out of the daemon process and off its event loop).
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from fleet.link.config import FleetConfig
from fleet.mission.types import match_vehicles
from fleet.params import FlightTolerances
from planner.io import Plan, plan_from_dict
from planner.mission import FlyCheck, check_flyable
from planner.params import PlannerParams


def gate_plan(plan: Plan, fleet: FleetConfig, planner: PlannerParams, flight: FlightTolerances,
              *, accept_incomplete: bool = False, use_scene: bool = True) -> FlyCheck:
    """The verdict on ``plan`` for this fleet and config (see the module docstring). Raises
    FleetError when the plan's vehicles do not match the fleet's."""
    pairs = match_vehicles(plan, fleet)
    launch = {str(vp.id): (None if vc.launch_enu_m is None
                           else np.asarray(vc.launch_enu_m, dtype=np.float64))
              for vp, vc in pairs}
    return check_flyable(plan, planner.safety, planner.limits,
                         accept_incomplete=accept_incomplete, launch_enu_m=launch,
                         launch_tolerance_m=flight.home_tolerance_m, use_scene=use_scene,
                         battery=planner.battery,
                         min_capture_interval_s=planner.search.min_capture_interval_s)


def gate_request(plan_json: str, where: str, fleet: FleetConfig, planner: PlannerParams,
                 flight: FlightTolerances, accept_incomplete: bool) -> dict[str, Any]:
    """The plain data ``gate_in_worker`` takes (all JSON-ready)."""
    return {"plan_json": plan_json, "where": where, "fleet": fleet.model_dump(mode="json"),
            "planner": planner.model_dump(mode="json"), "flight": flight.model_dump(mode="json"),
            "accept_incomplete": bool(accept_incomplete)}


def gate_in_worker(req: dict[str, Any]) -> dict[str, Any]:
    """``gate_plan`` on the data of ``gate_request``; returns ``FlyCheck.to_dict()`` (a plan
    that does not even parse, or does not match the fleet, is one reason)."""
    from fleet.errors import FleetError
    from planner.errors import PlannerError

    try:
        plan = plan_from_dict(json.loads(req["plan_json"]), str(req.get("where") or "<plan>"))
        check = gate_plan(plan, FleetConfig.model_validate(req["fleet"]),
                          PlannerParams.model_validate(req["planner"]),
                          FlightTolerances.model_validate(req["flight"]),
                          accept_incomplete=bool(req.get("accept_incomplete")))
    except (PlannerError, FleetError) as err:
        check = FlyCheck(reasons=[str(err)])
    return check.to_dict()
