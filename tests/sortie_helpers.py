"""Shared helpers of the sortie tests: a tiny mission that needs two batteries."""

from __future__ import annotations

from typing import Any

import numpy as np
from fly_helpers import ORIGIN

from planner.energy import EnergyParams
from planner.io import Capture, Plan, VehiclePlan
from planner.mission import SortieContext, split_plan
from planner.params import BatteryParams, GeoOrigin, PlannerParams, VehicleLimits
from planner.search import SafetyChecker
from planner.traj import min_jerk_through

LIMITS = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
#: usable 1.28 Wh (about 30 s of hover): the looped mission below needs about 1.45 Wh per
#: vehicle (its 27 s flight, the climb and the landing): two sorties of about 17 s
BATTERY = BatteryParams(capacity_wh=1.6, reserve_pct=20.0, cut_step_s=2.0, swap_s=60.0)


def looped_plan(n: int = 2, spacing_m: float = 20.0, base_alt_m: float = 3.0,
                stagger_m: float = 2.0, leg_m: float = 10.0, n_captures: int = 6,
                launch_enu: np.ndarray | None = None, origin: GeoOrigin = ORIGIN) -> Plan:
    """n vehicles, launch points ``spacing_m`` apart along east (or ``launch_enu`` (n, 3)),
    each flying out ``leg_m`` north, back past its start point and out again, then home (about
    27 s), with captures."""
    vehicles = []
    for i in range(n):
        launch = np.array([i * spacing_m, -5.0, 0.0]) if launch_enu is None else \
            np.asarray(launch_enu[i], dtype=np.float64)
        start = launch + np.array([0.0, 0.0, base_alt_m + i * stagger_m])
        wps = start + np.array([[0, 0, 0], [0, leg_m, 0], [3, 0, 0], [0, leg_m, 0], [0, 0, 0]],
                               dtype=float)
        traj = min_jerk_through(wps, None, limits=LIMITS, yaw_rad=np.zeros(5))
        caps = []
        for k in range(n_captures):
            t = traj.duration_s * (k + 1) / (n_captures + 1)
            caps.append(Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.5))
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, traj, caps))
    return Plan(origin=origin, scene_path=None, scene_sha256="0" * 64, params={},
                vehicles=vehicles, metrics={}, scene_name="synthetic")


def sortie_params(battery: BatteryParams = BATTERY) -> PlannerParams:
    return PlannerParams(limits=LIMITS, battery=battery)


def open_sky_context(params: PlannerParams) -> SortieContext:
    """Legs checked for separation only (a synthetic plan has no scene: clearance 1 km)."""
    checker = SafetyChecker(lambda p: np.full(len(p), 1e3), 0.0, params)
    return SortieContext(checker, 30.0, params, EnergyParams())


def split_looped(n: int = 2, battery: BatteryParams = BATTERY) -> tuple[Plan, Plan]:
    """(unsplit, split) looped plans; the split records the params (limits, battery)."""
    plan = looped_plan(n)
    params = sortie_params(battery)
    plan.params = params.model_dump(mode="json")
    return plan, split_plan(plan, params, open_sky_context(params))


#: usable 1.92 Wh: the 49 s looped mission of three vehicles 12 m apart needs two sorties
WIDE = BATTERY.model_copy(update={"capacity_wh": 2.4, "replan_task_s": 8.0})


def split_wide() -> tuple[Plan, PlannerParams]:
    """(split plan, params): three looped vehicles 12 m apart, two sorties of ``WIDE``."""
    params = sortie_params(WIDE)
    plan = looped_plan(3, spacing_m=12.0, leg_m=20.0)
    plan.params = params.model_dump(mode="json")
    return split_plan(plan, params, open_sky_context(params)), params


def sortie_plan_worker(req: dict[str, Any]) -> dict[str, Any]:
    """A daemon planning worker for tests (``daemon.planning_worker``): the looped mission at
    the request's launch points, split for ``BATTERY`` into two sorties (a real plan file)."""
    from daemon_helpers import launch_points

    from planner.io import write_plan

    n = int(req["n_uavs"])
    launch = np.asarray(req["launch_enu_m"]) if req["launch_enu_m"] else launch_points(n)
    origin = GeoOrigin(**req["origin"]) if req["origin"] else GeoOrigin()
    plan = looped_plan(n, launch_enu=launch, origin=origin)
    params = sortie_params()
    plan.params = params.model_dump(mode="json")
    split = split_plan(plan, params, open_sky_context(params))
    write_plan(split, req["out_path"])
    return {"path": req["out_path"], "metrics": {"sorties": len(split.sorties or [])}}
