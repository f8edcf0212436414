"""What real PX4 taught the flight code, checked without PX4 (fast): link health from any
message, the parameter-apply wait, PX4's takeoff-altitude announcement, failsafe parameters a
build may lack, and the acceleration feed-forward model (drag, velocity-loop D term)."""

from __future__ import annotations

import asyncio
import math
from typing import Any

import numpy as np
import pytest

from fleet.errors import CommandFailed
from fleet.link import Vehicle, VehicleConfig, announced_takeoff_alt_m
from fleet.params import FlightTolerances
from fleet.safety.preflight import _failsafe_params
from fleet.stream import ClockState, SetpointGenerator
from planner.frames import VehicleFrame
from planner.params import GeoOrigin
from planner.traj import min_jerk_through


class FakeTime:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def _vehicle(now: FakeTime, **tol: Any) -> Vehicle:
    vc = VehicleConfig(id="uav1", url="udpin://127.0.0.1:1", system_id=1)
    return Vehicle(vc, FlightTolerances(**tol), time_fn=now)


def test_link_is_alive_on_any_message_not_heartbeats_alone() -> None:
    """PX4 sends its HEARTBEAT every ~1.01 s: a late one must not mean a lost link while
    position keeps arriving (it paused real missions with false link_lost)."""
    now = FakeTime()
    v = _vehicle(now, link_timeout_s=1.5)
    position_cb = v.telemetry.make_callback("position_velocity_ned")
    v.telemetry.on_heartbeat(type("HB", (), {"system_id": 1, "component_id": 1})(), None)
    for _ in range(60):  # 2 s of 30 Hz position, no heartbeat
        now.t += 1 / 30
        position_cb(object(), None)
    assert now.t - v.telemetry.last_heartbeat_s > 1.5
    assert v.link_ok and v.link_age_s == pytest.approx(0.0)
    now.t += 1.49
    assert v.link_ok
    now.t += 0.02  # nothing at all for 1.51 s
    assert not v.link_ok


def test_takeoff_waits_for_the_navigator_parameter_update() -> None:
    now = FakeTime()
    v = _vehicle(now, param_apply_s=1.2)
    slept: list[float] = []

    async def fake_sleep(s: float) -> None:
        slept.append(s)

    async def main() -> None:
        orig = asyncio.sleep
        asyncio.sleep = fake_sleep  # type: ignore[assignment]
        try:
            await v.wait_params_applied()  # no write yet: no wait
            v.last_param_write_s = now.t - 0.3
            await v.wait_params_applied()
        finally:
            asyncio.sleep = orig

    asyncio.run(main())
    assert slept == [pytest.approx(0.9)]


def test_takeoff_altitude_announced_by_px4_is_parsed() -> None:
    now = FakeTime()
    v = _vehicle(now)
    cb = v.telemetry.make_callback("status_text")
    cb(type("T", (), {"text": "Using default takeoff altitude: 2.5 m\t"})(), None)
    t_cmd = now.t
    now.t += 0.1
    assert announced_takeoff_alt_m(v, t_cmd) == pytest.approx(2.5)
    assert announced_takeoff_alt_m(v, t_cmd + 0.05) is None  # said before the command
    cb(type("T", (), {"text": "Using takeoff altitude: 6.0 m"})(), None)  # the simulator
    assert announced_takeoff_alt_m(v, t_cmd + 0.05) == pytest.approx(6.0)


class ParamVehicle:
    """A vehicle with a parameter store; names not in it are absent (PX4 stays silent)."""

    def __init__(self, params: dict[str, int]) -> None:
        self.id = "uav1"
        self.params = dict(params)
        self.failsafe_report: dict[str, Any] = {}

    async def get_param(self, name: str, kind: str = "int") -> float:
        if name not in self.params:
            raise CommandFailed(f"reading {name} failed: TIMEOUT", self.id)
        return float(self.params[name])

    async def set_param(self, name: str, value: float, kind: str = "int") -> None:
        self.params[name] = int(value)


def test_failsafe_params_a_build_lacks_are_reported_not_required() -> None:
    tol = FlightTolerances()
    v = ParamVehicle({"COM_OBL_RC_ACT": 0, "COM_RCL_EXCEPT": 1})
    reasons = asyncio.run(_failsafe_params(v, tol))  # type: ignore[arg-type]
    assert reasons == []
    assert v.params == {"COM_OBL_RC_ACT": 5, "COM_RCL_EXCEPT": 5}
    assert v.failsafe_report == {"set": {"COM_OBL_RC_ACT": [0, 5], "COM_RCL_EXCEPT": [1, 5]},
                                 "unchanged": {}, "absent": ["NAV_DLL_ACT"]}
    # the offboard-loss action is required: a build without it cannot fly offboard safely
    v = ParamVehicle({"COM_RCL_EXCEPT": 4, "NAV_DLL_ACT": 1})
    reasons = asyncio.run(_failsafe_params(v, tol))  # type: ignore[arg-type]
    assert len(reasons) == 1 and "COM_OBL_RC_ACT" in reasons[0]
    assert v.failsafe_report["unchanged"] == {"COM_RCL_EXCEPT": 4, "NAV_DLL_ACT": 1}


def test_acceleration_feed_forward_carries_drag_and_the_d_term() -> None:
    origin = GeoOrigin(lat=47.397742, lon=8.545594, alt=489.4)
    frame = VehicleFrame(origin, origin)
    traj = min_jerk_through(np.array([[0.0, 0, 5], [10, 5, 5], [20, 0, 6]]), None)
    plain = SetpointGenerator("uav1", traj, frame)
    ff = SetpointGenerator("uav1", traj, frame, drag_per_s=1.0)
    ff.acc_xy_gain = 1.2
    st = ClockState(t_s=0.0, tau_s=traj.duration_s * 0.3, rate=1.0, rate_dot=0.0)
    a, b = plain.at(st), ff.at(st)
    assert np.allclose(a.pos_ned, b.pos_ned) and np.allclose(a.vel_ned, b.vel_ned)
    assert np.allclose(a.acc_enu, b.acc_enu)  # the trajectory's own acceleration is kept
    want_enu = np.array([1.2 * a.acc_enu[0], 1.2 * a.acc_enu[1], a.acc_enu[2]]) + a.vel_enu
    assert np.allclose(b.acc_ned, frame.vector_enu_to_ned(want_enu))
    assert float(np.linalg.norm(a.vel_enu)) > 1.0 and not math.isclose(
        float(np.linalg.norm(b.acc_ned - a.acc_ned)), 0.0)
    # at rest (hover) the feed-forward adds nothing
    h = ff.hold_at([1.0, 2.0, 5.0], 0.0)
    assert np.allclose(h.acc_ned, 0.0)


def _bindable(port: int) -> bool:
    import socket
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        s.bind(("127.0.0.1", port))
        return True
    except OSError:
        return False
    finally:
        s.close()


def test_daemon_releases_the_vehicle_ports_after_a_failed_grounded_mission() -> None:
    """The daemon kept udp 14540-14542 bound after a failed mission (real PX4): no other
    ground tool could reach the vehicles. Real MAVSDK connections to the simulated fleet."""
    import sys
    from pathlib import Path

    from daemon.config import ReconfleetConfig
    from daemon.service import MissionContext, MissionController, PlanningWorker, StateMachine
    from fleet.mission import FleetMission
    sys.path.insert(0, str(Path(__file__).parent))
    from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances

    plan = synthetic_plan(2)
    events: list[str] = []

    class Output:
        """Records what the controller tells the outside world (MissionOutput)."""

        def event(self, kind: str, message: str, **_kw: Any) -> None:
            events.append(message)

        def transition(self, tr: Any) -> None: ...

        def publish_status(self) -> None: ...

        def publish_progress(self) -> None: ...

        def serve_plan(self, plan_bytes: bytes | None) -> None: ...

        async def release_vehicles(self) -> None: ...

    def no_spawn(coro: Any, name: str) -> Any:
        raise AssertionError(f"nothing to spawn here ({name})")

    with sim_for(plan, 15430, params=QUICK_SIM):
        m = FleetMission(plan, fleet_for(2, 15430), tolerances(), safety())
        ctx = MissionContext(StateMachine(), ["uav1", "uav2"])
        ops = MissionController(ReconfleetConfig(), ctx, Output(), PlanningWorker(),
                                no_spawn, Path("unused"), plan_loader=lambda p: plan)

        async def main() -> tuple[bool, bool]:
            await m.connect()
            bound = not _bindable(15430) and not _bindable(15431)
            ctx.mission = m
            await ops._release_if_grounded(m)
            return bound, ctx.mission is None

        bound, released = asyncio.run(main())
    assert bound and released
    assert _bindable(15430) and _bindable(15431)
    assert any("released" in e for e in events)


def test_closed_vehicles_destroy_their_plugins_explicitly() -> None:
    """A MAVSDK plugin object collected by the garbage collector destroys itself in ``__del__``,
    waiting for MAVSDK's IO thread; run inside MAVSDK's log callback that deadlocked a test
    worker. Every plugin a vehicle creates is kept alive by fleet.link.mavsdk_runtime until the
    vehicle's close() destroys it explicitly. Real MAVSDK connections to the simulated fleet."""
    import sys
    from pathlib import Path

    from fleet.link import mavsdk_runtime
    from fleet.mission import FleetMission
    sys.path.insert(0, str(Path(__file__).parent))
    from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances

    plan = synthetic_plan(2)
    with sim_for(plan, 15470, params=QUICK_SIM):
        m = FleetMission(plan, fleet_for(2, 15470), tolerances(), safety())

        async def main() -> tuple[int, int, list[Any]]:
            await m.connect()
            mine = [p for v in m.vehicles.values() for p in (
                v.telemetry_plugin, v.action, v.setpoints.offboard, v.param)]
            mine += [c for cam in m.cameras.values() for c in (cam.camera, cam.gimbal) if c]
            kept = sum(p in mavsdk_runtime._LIVE_PLUGINS for p in mine)
            await m.close()
            left = sum(p in mavsdk_runtime._LIVE_PLUGINS for p in mine)
            return kept, left, [v.telemetry_plugin for v in m.vehicles.values()]

        kept, left, tel = asyncio.run(main())
    assert kept >= 8 and left == 0
    assert tel == [None, None]
