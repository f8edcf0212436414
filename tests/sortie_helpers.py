"""Shared helpers of the sortie tests: a tiny mission that needs two batteries."""

from __future__ import annotations

import numpy as np
from fly_helpers import ORIGIN

from planner.energy import EnergyParams
from planner.io import Capture, Plan, VehiclePlan
from planner.mission import SortieContext, split_plan
from planner.params import BatteryParams, PlannerParams, VehicleLimits
from planner.search import SafetyChecker
from planner.traj import min_jerk_through

LIMITS = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
#: usable 1.28 Wh (about 30 s of hover): the looped mission below needs about 1.45 Wh per
#: vehicle (its 27 s flight, the climb and the landing): two sorties of about 17 s
BATTERY = BatteryParams(capacity_wh=1.6, reserve_pct=20.0, cut_step_s=2.0, swap_s=60.0)


def looped_plan(n: int = 2, spacing_m: float = 20.0, base_alt_m: float = 3.0,
                stagger_m: float = 2.0, leg_m: float = 10.0, n_captures: int = 6) -> Plan:
    """n vehicles, launch points ``spacing_m`` apart along east, each flying out ``leg_m``
    north, back past its start point and out again, then home (about 27 s), with captures."""
    vehicles = []
    for i in range(n):
        launch = np.array([i * spacing_m, -5.0, 0.0])
        start = launch + np.array([0.0, 0.0, base_alt_m + i * stagger_m])
        wps = start + np.array([[0, 0, 0], [0, leg_m, 0], [3, 0, 0], [0, leg_m, 0], [0, 0, 0]],
                               dtype=float)
        traj = min_jerk_through(wps, None, limits=LIMITS, yaw_rad=np.zeros(5))
        caps = []
        for k in range(n_captures):
            t = traj.duration_s * (k + 1) / (n_captures + 1)
            caps.append(Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.5))
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, traj, caps))
    return Plan(origin=ORIGIN, scene_path=None, scene_sha256="0" * 64, params={},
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
