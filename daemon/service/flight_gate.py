"""The daemon's side of the gate before anything arms (``fleet.safety.plan_gate``), and the safety
numbers in force as the status shows them.

``gate_for_start`` runs ``fleet.safety.plan_gate.gate_in_worker`` in the planning worker process on
the
exact plan the daemon would fly (serialised from memory, not re-read from disk), with the
daemon's config: the validity check under the config's d_safe, d_clear and limits, launch
points, the scene where it is at hand, completion. ``start`` refuses on any reason before a
mission directory exists or a vehicle is connected.

``weaker_than_config`` lets ``cmd/plan`` refuse parameter overrides that would plan below the
config's safety numbers or beyond its vehicle limits (``start`` would refuse that plan anyway).

``safety_in_force`` is the one place the status takes its safety numbers from: the config's
``planner.safety`` (the plan's recorded numbers are only checked against them).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from daemon.config import ReconfleetConfig
from daemon.service.planning import PlanningFailed
from daemon.service.workers import Worker
from planner.errors import PlannerError
from planner.mission import FlyCheck, planned_safety
from planner.params import PlannerParams, SafetyParams

if TYPE_CHECKING:
    from planner.io import Plan

GATE_WORKER = "fleet.safety.plan_gate:gate_in_worker"


async def gate_for_start(worker: Worker, plan: Plan, where: str, cfg: ReconfleetConfig,
                         accept_incomplete: bool, timeout_s: float) -> FlyCheck:
    """The verdict on ``plan`` for this daemon's fleet and config (never raises for a bad
    plan: a plan that cannot be checked is refused with the reason)."""
    from fleet.safety import gate_request
    from planner.io import plan_to_json

    try:
        text = plan_to_json(plan, where)
    except PlannerError as err:
        return FlyCheck(reasons=[str(err)])
    req = gate_request(text, where, cfg.fleet, cfg.planner, cfg.flight, accept_incomplete)
    try:
        out = await worker.call(GATE_WORKER, req, timeout_s)
    except PlanningFailed as err:
        return FlyCheck(reasons=[f"the plan check could not run: {err.reason}"])
    return FlyCheck.from_dict(out)


def safety_in_force(cfg: ReconfleetConfig) -> dict[str, Any]:
    """The safety numbers every check and the flight monitor use, and where they come from."""
    sf = cfg.planner.safety
    return {"d_safe_m": sf.d_safe_m, "d_clear_m": sf.d_clear_m,
            "separation_margin_m": sf.separation_margin_m,
            "planned_separation_m": sf.planned_separation_m,
            "source": "built-in defaults" if sf == SafetyParams() else "config planner.safety"}


def plan_safety_info(plan: Plan) -> dict[str, Any]:
    """What the status says about a plan's own safety numbers and completion."""
    completion = plan.completion_status()
    return {"planned_safety": planned_safety(plan),
            "completion": None if completion is None else completion.to_dict()}


_FLOORS = ("d_safe_m", "d_clear_m")  # planning below the config's is weaker
_CEILINGS = ("v_xy_mps", "v_up_mps", "v_down_mps", "a_max_mps2", "yaw_rate_dps")


def weaker_than_config(params: PlannerParams, config: PlannerParams) -> list[str]:
    """What in ``params`` (merged overrides) is below the config's safety numbers or beyond its
    vehicle limits."""
    out = [f"params.safety.{k} {getattr(params.safety, k):g} is below the config's "
           f"{getattr(config.safety, k):g}"
           for k in _FLOORS if getattr(params.safety, k) < getattr(config.safety, k)]
    out += [f"params.limits.{k} {getattr(params.limits, k):g} is above the config's "
            f"{getattr(config.limits, k):g}"
            for k in _CEILINGS if getattr(params.limits, k) > getattr(config.limits, k)]
    return out
