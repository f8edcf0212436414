"""Shared helpers of the fleet-fly tests: synthetic plans, fleets and simulated vehicles."""

from __future__ import annotations

import asyncio
import contextlib
import math
from collections.abc import Callable, Iterable, Iterator
from typing import Any

import numpy as np
from sim_helpers import GUARD_SCALE, QUICK_BRISK_SIM, with_vertical_limits

from fleet.link import FleetConfig, VehicleConfig, VehicleLink
from fleet.mission import MissionCore
from fleet.params import FlightTolerances, SimParams
from fleet.sim import SimFleet, sim_specs_for
from fleet.stream import wait_for_condition
from planner.io import Capture, Plan, VehiclePlan
from planner.params import GeoOrigin, SafetyParams, VehicleLimits
from planner.traj import min_jerk_through

ORIGIN = GeoOrigin(lat=47.397742, lon=8.545594, alt=489.4)
#: the simulator's fast timing profile (3 s boot, quick takeoff and landing): flight tests whose
#: subject is not takeoff/landing timing use it (fleet.sim.profiles; the default is PX4 SIH's)
FAST_SIM = SimParams(timing_profile="fast")
#: quicker still (1 s boot, 0.3 s spool-up, 0.3 s landing detection) and brisk (5 m/s climb,
#: 3 m/s landing, PX4's vertical limits raised to match: sim_helpers.QUICK_BRISK_SIM): the
#: real-time flights over MAVSDK whose subject is neither takeoff/landing timing nor PX4's
#: speed profiles (``sim_for(..., params=QUICK_SIM)``)
QUICK_SIM = QUICK_BRISK_SIM


def synthetic_plan(n: int = 3, spacing_m: float = 20.0, base_alt_m: float = 4.0,
                   stagger_m: float = 2.0, side_m: float = 10.0, n_captures: int = 3,
                   origin: GeoOrigin = ORIGIN) -> Plan:
    """n vehicles with launch points ``spacing_m`` apart along east (y = -5 m), each flying a
    square of side ``side_m`` north of its launch point at its own altitude and back to its
    start point, at rest at both ends; ``n_captures`` captures spread along the square.
    """
    limits = VehicleLimits(v_xy_mps=3.0, a_max_mps2=1.5)
    vehicles = []
    for i in range(n):
        launch = np.array([i * spacing_m, -5.0, 0.0])
        z = base_alt_m + i * stagger_m
        start = launch + np.array([0.0, 0.0, z])
        offsets = np.array([[0, 0, 0], [0, side_m, 0], [side_m / 2, side_m, 0],
                            [side_m / 2, 0, 0], [0, 0, 0]], dtype=float)
        wps = start + offsets
        yaw = np.array([0.0, 0.0, math.pi / 2, math.pi, math.pi])
        traj = min_jerk_through(wps, None, limits=limits, yaw_rad=yaw)
        caps = []
        for k in range(n_captures):
            t = traj.duration_s * (k + 1) / (n_captures + 1)
            caps.append(Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.5))
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, traj, caps))
    return Plan(origin=origin, scene_path=None, scene_sha256="0" * 64, params={},
                vehicles=vehicles, metrics={}, scene_name="synthetic")


def fleet_for(n: int, base_port: int, has_camera: bool = True) -> FleetConfig:
    return FleetConfig(vehicles=[
        VehicleConfig(id=f"uav{i + 1}", url=f"udpin://127.0.0.1:{base_port + i}",
                      system_id=i + 1, has_camera=has_camera) for i in range(n)])


def tolerances(**kw: Any) -> FlightTolerances:
    base: dict[str, Any] = {"connect_timeout_s": 10.0, "health_timeout_s": 20.0,
                            "hover_timeout_s": 30.0, "takeoff_timeout_s": 40.0,
                            "land_timeout_s": 60.0, "pause_decel_s": 1.5,
                            "resume_accel_s": 1.5}
    base.update(kw)
    return FlightTolerances(**base)


def safety(**kw: Any) -> SafetyParams:
    return SafetyParams(**kw)


def launch_points(plan: Plan) -> np.ndarray:
    return np.array([v.launch_enu for v in plan.vehicles])


@contextlib.contextmanager
def sim_for(plan: Plan, base_port: int, **kw: Any) -> Iterator[SimFleet]:
    kw.setdefault("params", FAST_SIM)
    specs = with_vertical_limits(sim_specs_for(launch_points(plan), plan.origin), kw["params"])
    fleet = SimFleet(specs, base_port=base_port, **kw)
    fleet.start()
    try:
        yield fleet
    finally:
        fleet.stop()


async def wait_for(on: MissionCore | Iterable[VehicleLink], cond: Callable[[], bool],
                   timeout_s: float) -> bool:
    """Until ``cond()``; False after ``GUARD_SCALE * timeout_s`` (a hang guard: ``timeout_s``
    is what an idle machine needs, generously; sim_helpers.GUARD_SCALE).

    ``on``: what ``cond`` reads. A mission: ``cond`` is checked again at every telemetry
    arrival from its vehicles (``VehicleLink.add_waker``), at every event it emits
    (``on_event``) and, for what its clocks drive (mission time, a ramp), at least every
    ``tol.wait_recheck_s`` (as ``MissionCore.wait_until``). Vehicle links: at every telemetry
    arrival from them. Nothing sleeps in a loop to look again."""
    changed = asyncio.Event()
    if isinstance(on, MissionCore):
        links, recheck_s = list(on.vehicles.values()), on.tol.wait_recheck_s
    else:
        links, recheck_s = list(on), None

    def wake(_event: object = None) -> None:
        changed.set()

    for v in links:
        v.add_waker(changed)
    if isinstance(on, MissionCore):
        on.on_event.append(wake)
    try:
        return await wait_for_condition(cond, changed, GUARD_SCALE * timeout_s, recheck_s)
    finally:
        if isinstance(on, MissionCore):
            on.on_event.remove(wake)
        for v in links:
            v.remove_waker(changed)


async def fly_for(m: MissionCore, seconds: float) -> None:
    """Until the mission clock ran ``seconds`` further (an observation window in mission time:
    a loaded machine stretches it in wall time, not in what the fleet flew)."""
    t_end_s = m.mission_time_s + seconds
    assert await wait_for(m, lambda: m.mission_time_s >= t_end_s, 10.0 + 2.0 * seconds), \
        f"the mission clock did not reach {t_end_s:.1f} s (at {m.mission_time_s:.1f} s)"
