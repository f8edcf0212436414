"""The scenario bench_fleet.py flies: ``long_plan`` (n vehicles flying 10 m x 40 m lane loops
for a given mission time, a photo every 8 s) and ``DriftingGenerator`` (a commanded drift of
one vehicle's setpoints, for PX4, which has no drift injection)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fleet.stream import Setpoint, SetpointGenerator
from planner.io import Capture, Plan, VehiclePlan
from planner.params import GeoOrigin, VehicleLimits
from planner.traj import min_jerk_through

ORIGIN = GeoOrigin()
LANE_M = 25.0


def long_plan(minutes: float, n: int = 3) -> Plan:
    """n vehicles flying lanes (10 m x 40 m loops) for about ``minutes`` of mission time."""
    lim = VehicleLimits(v_xy_mps=4.0, a_max_mps2=1.5)
    target = minutes * 60.0
    vehicles = []
    for i in range(n):
        launch = np.array([i * LANE_M, -5.0, 0.0])
        start = launch + np.array([0.0, 0.0, 5.0 + 2.0 * i])
        loop = np.array([[0, 40, 0], [10, 40, 0], [10, 0, 0], [0, 0, 0]], dtype=float)
        k = 1
        while True:  # interior knots are flown through: add loops until long enough
            wps = np.vstack([start] + [start + loop] * k)
            traj = min_jerk_through(wps, None, limits=lim)
            if traj.duration_s >= target:
                break
            k = max(k + 1, math.ceil(k * target / traj.duration_s))
        caps = [Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.6)
                for t in np.arange(4.0, traj.duration_s - 4.0, 8.0)]
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, traj, caps))
    return Plan(origin=ORIGIN, scene_path=None, scene_sha256="0" * 64, params={},
                vehicles=vehicles, metrics={}, scene_name="bench")


class DriftingGenerator(SetpointGenerator):
    """uav1's setpoints with an offset growing at ``vel_enu`` (m/s) once ``start()``ed: a
    commanded drift for PX4, which has no drift injection."""

    def __init__(self, base: SetpointGenerator) -> None:
        super().__init__(base.vehicle_id, base.trajectory, base.frame, base.drag_per_s)
        self.acc_xy_gain = base.acc_xy_gain
        self.vel_enu = np.zeros(3)
        self.t0: float | None = None

    def at(self, state: Any) -> Setpoint:
        sp = super().at(state)
        if self.t0 is None:
            return sp
        off = self.vel_enu * (state.t_s - self.t0)
        return self.make(sp.tau_s, sp.pos_enu + off, sp.vel_enu + self.vel_enu, sp.acc_enu,
                         sp.yaw_rad, sp.yaw_rate_rad_s)
