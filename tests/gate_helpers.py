"""Plans the gate before anything arms must refuse (tests of planner.mission.flyable /
fleet.safety.plan_gate),
and a planning worker that hands them to a real daemon.

Every plan here is a real, readable plan file (planner.io.planfile validates it): one small square
per vehicle north of its launch point, at rest at both ends. What makes one unflyable is a single
edit: uav2 flown 1 m beside uav1 ("beside"), planned with d_safe 3 m ("weak"), or marked
incomplete ("short").
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.io import Capture, Plan, VehiclePlan, plan_params_dict
from planner.io.planfile import Completion
from planner.params import GeoOrigin, PlannerParams, SafetyParams, VehicleLimits
from planner.traj import PiecewiseQuintic, min_jerk_through

#: worker seeds -> the edit (daemon test: ``cmd/plan {"seed": ...}``)
SEED_EDITS = {1: "beside", 2: "short", 3: "weak"}


def squares_plan(launch: np.ndarray, params: PlannerParams | None = None,
                 side_m: float = 8.0) -> Plan:
    """A valid plan: vehicle i flies a square of side ``side_m`` at 5 + 2 i m and back."""
    limits = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
    vehicles = []
    for i, p in enumerate(np.asarray(launch, dtype=float)):
        start = p + np.array([0.0, 0.0, 5.0 + 2.0 * i])
        sq = np.array([[0, 0, 0], [0, side_m, 0], [side_m, side_m, 0], [side_m, 0, 0],
                       [0, 0, 0]], dtype=float)
        yaw = np.array([0.0, 0.0, math.pi / 2, math.pi, math.pi])
        tr = min_jerk_through(start + sq, None, limits=limits, yaw_rad=yaw)
        caps = [Capture(float(t), tr.position(t), float(tr.yaw(t)), -0.5)
                for t in tr.duration_s * np.array([0.25, 0.5, 0.75])]
        vehicles.append(VehiclePlan(f"uav{i + 1}", p.copy(), tr, caps))
    return Plan(origin=GeoOrigin(), scene_path=None, scene_sha256="0" * 64,
                params=plan_params_dict(params or PlannerParams()), vehicles=vehicles,
                metrics={}, scene_name="squares",
                completion=Completion(True, 0.95, 0.92, "coverage target 92% reached"))


def beside(plan: Plan, gap_m: float = 1.0) -> Plan:
    """uav2 flies uav1's trajectory ``gap_m`` east of it, from a launch point as far east."""
    v1, v2 = plan.vehicles[0], plan.vehicles[1]
    d = v1.trajectory.to_dict()
    for seg in d["segments"]:
        seg["x"][0] += gap_m
    v2.trajectory = PiecewiseQuintic.from_dict(d)
    v2.launch_enu = v1.launch_enu + np.array([gap_m, 0.0, 0.0])
    shift = np.array([gap_m, 0.0, 0.0])
    v2.captures = [Capture(c.t_s, c.pos_enu + shift, c.yaw_rad, c.gimbal_pitch_rad)
                   for c in v1.captures]
    return plan


def weak(plan: Plan, d_safe_m: float = 3.0) -> Plan:
    """The same plan, recorded as planned with a smaller d_safe."""
    p = PlannerParams().model_copy(update={"safety": SafetyParams(d_safe_m=d_safe_m)})
    plan.params = plan_params_dict(p)
    return plan


def short(plan: Plan) -> Plan:
    """The same plan, marked incomplete (cut short by the work budget)."""
    plan.completion = Completion(False, 0.44, 0.92, "planning work budget (6000 expansions)")
    return plan


EDITS = {"beside": beside, "short": short, "weak": weak}


def bad_plan_worker(req: dict[str, Any]) -> dict[str, Any]:
    """Planning worker for the daemon test: ``squares_plan`` with the edit of its seed."""
    from daemon.service import report_progress
    from planner.io import write_plan

    report_progress({"round": 1, "coverage": 1.0, "elapsed_s": 0.1, "message": "squares"})
    plan = squares_plan(np.asarray(req["launch_enu_m"], dtype=float))
    edit = SEED_EDITS.get(int(req["seed"]))
    if edit is not None:
        plan = EDITS[edit](plan)
    write_plan(plan, req["out_path"])
    return {"path": req["out_path"], "metrics": {}}
