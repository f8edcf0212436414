"""The simulated fleet through real MAVSDK (mavsdk 4.1, asyncio API) over UDP on 127.0.0.1."""

from __future__ import annotations

import asyncio
import math
from dataclasses import replace
from typing import Any

import numpy as np
import pytest
from sim_helpers import GUARD_SCALE, connect, free_base_port, sim_seconds, until, wait_for

from fleet.params import SimParams
from fleet.sim import Px4Mode, SimFleet, sim_specs_for
from fleet.sim.navigator import NAV_PARAM_INTERVAL_S
from planner.params import GeoOrigin

mavsdk = pytest.importorskip("mavsdk")

from mavsdk.asyncio.plugins.action import ActionAsync, ActionError  # noqa: E402
from mavsdk.asyncio.plugins.camera import CameraAsync  # noqa: E402
from mavsdk.asyncio.plugins.gimbal import GimbalAsync, GimbalMode, SendMode  # noqa: E402
from mavsdk.asyncio.plugins.offboard import (  # noqa: E402
    AccelerationNed,
    OffboardAsync,
    OffboardError,
    PositionNedYaw,
    VelocityNedYaw,
)
from mavsdk.asyncio.plugins.param import ParamAsync  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync  # noqa: E402

LAUNCH = np.array([[0.0, 0.0, 0.0], [20.0, 0.0, 0.0], [0.0, 25.0, 0.0]])
#: the quick timing profile (1 s boot, 3 m/s climb, 1.5 m/s landing): this file's subject is
#: the MAVLink/MAVSDK surface, not PX4's takeoff and landing speeds (tests/test_sim_fidelity.py)
QUICK = SimParams(timing_profile="quick")
OFFBOARD_STREAM_FIRST_S = 1.3  # PX4 wants a setpoint stream for more than a second
QUICK_DISARM = {"COM_DISARM_LAND": 0.5}


def _specs(n: int) -> list:
    return [replace(s, params=QUICK_DISARM) for s in sim_specs_for(LAUNCH[:n], GeoOrigin())]


@pytest.mark.timeout(GUARD_SCALE * 90)
def test_three_vehicles_fly_offboard_capture_and_land() -> None:
    base = free_base_port(3)
    with SimFleet(_specs(3), base_port=base, seed=3, params=QUICK) as fleet:
        asyncio.run(_fly_three(fleet, base))
        assert not fleet.errors


async def _fly_three(fleet: SimFleet, base: int) -> None:
    m, systems = await connect(base, 3)
    try:
        await _fly_three_scenario(fleet, systems)
    finally:
        m.destroy()


async def _fly_three_scenario(fleet: SimFleet, systems: dict) -> None:
    assert sorted(systems) == [1, 2, 3]
    tel = {i: TelemetryAsync(s) for i, s in systems.items()}
    act = {i: ActionAsync(s) for i, s in systems.items()}
    # each vehicle's GPS global origin is its own home
    origins = {i: await tel[i].get_gps_global_origin() for i in systems}
    for i, o in origins.items():
        home = fleet.vehicle(i).spec.home
        assert o.latitude_deg == pytest.approx(home.lat, abs=1e-6)
        assert o.longitude_deg == pytest.approx(home.lon, abs=1e-6)
    assert origins[1].longitude_deg != origins[2].longitude_deg
    assert origins[1].latitude_deg != origins[3].latitude_deg

    def healthy(h: Any) -> bool:
        return bool(h.is_armable and h.is_global_position_ok and h.is_home_position_ok
                    and h.is_local_position_ok)
    for i in systems:
        await until(tel[i].subscribe_health(), healthy, 10.0, f"vehicle {i} health",
                    tel[i].health)

    # parameters: read the PX4 defaults, set the failsafe ones, read them back
    par = ParamAsync(systems[1])
    assert await par.get_param_float("MPC_XY_P") == pytest.approx(0.95)
    assert await par.get_param_int("COM_OBL_RC_ACT") == 0
    await par.set_param_int("COM_OBL_RC_ACT", 5)
    await par.set_param_int("COM_RCL_EXCEPT", 4)
    await par.set_param_float("COM_OF_LOSS_T", 0.8)
    assert await par.get_param_int("COM_OBL_RC_ACT") == 5
    assert await par.get_param_int("COM_RCL_EXCEPT") == 4
    assert await par.get_param_float("COM_OF_LOSS_T") == pytest.approx(0.8)
    assert fleet.vehicle(1).store.get_int("COM_OBL_RC_ACT") == 5

    # arm and take off all three
    for i in systems:
        await act[i].set_takeoff_altitude(3.0)
    # PX4's navigator takes parameter changes at most once a second (the simulator models it:
    # fleet.sim NAV_PARAM_INTERVAL_S): vehicle 1's failsafe writes above used that update, so
    # its MIS_TAKEOFF_ALT counts only a second of the vehicle's time later, as the preflight
    # waits (a fixed 0.3 s wall sleep was too short on a loaded machine: it climbed to 2.5 m)
    t_written = max(fleet.vehicle(i).t for i in systems)

    await wait_for(fleet, lambda: all(fleet.vehicle(i).t > t_written + NAV_PARAM_INTERVAL_S
                                      for i in systems), 10.0,
                   "a navigator parameter update on every vehicle")
    for i in systems:
        await act[i].arm()
        await act[i].takeoff()
    for i in systems:
        await _mode_is(tel[i], FlightMode.HOLD, 15.0, f"vehicle {i} hovering after takeoff",
                       min_alt=2.6)
        await until(tel[i].subscribe_in_air(), bool, 2.0, f"vehicle {i} in the air",
                    tel[i].in_air)

    # offboard on vehicle 1: stream first, start, then fly a 2 m/s ramp north
    off = OffboardAsync(systems[1])
    await _stream_then_start(off, PositionNedYaw(0.0, 0.0, -3.0, 0.0))
    await _mode_is(tel[1], FlightMode.OFFBOARD, 3.0, "offboard")
    # the ramp runs on the simulator's clock: a loaded machine delays it, not its shape
    t0 = fleet.vehicle(1).t
    errs = []
    while (t := fleet.vehicle(1).t - t0) < 3.5:
        await off.set_position_velocity_acceleration_ned(
            PositionNedYaw(2.0 * t, 0.0, -3.0, 90.0), VelocityNedYaw(2.0, 0.0, 0.0, 90.0),
            AccelerationNed(0.0, 0.0, 0.0))
        if t > 2.5:
            truth = fleet.vehicle(1).true_state()
            errs.append(abs(truth.pos_ned[0] - 2.0 * t))
        await asyncio.sleep(0.05)
    pv = await tel[1].position_velocity_ned()
    assert pv.velocity.north_m_s == pytest.approx(2.0, abs=0.4)
    assert pv.position.north_m == pytest.approx(7.0, abs=1.0)
    assert max(errs) < 1.0
    att = await tel[1].attitude_euler()
    assert att.yaw_deg == pytest.approx(90.0, abs=5.0)

    # camera and gimbal on vehicle 2
    await _camera_and_gimbal(fleet, systems[2], tel[2])

    # hold, then land everything and wait for auto-disarm
    await off.stop()
    await _mode_is(tel[1], FlightMode.HOLD, 3.0, "hold after offboard stop")
    with pytest.raises(ActionError):
        await act[1].disarm()  # in the air: denied
    for i in systems:
        await act[i].land()
    for i in systems:
        await _disarmed(tel[i], 20.0, f"vehicle {i} landed and disarmed")
        # (EXTENDED_SYS_STATE runs at 1 Hz once MAVSDK sets its interval, as on PX4)
        await until(tel[i].subscribe_in_air(), _not, 2.0, f"vehicle {i} on the ground",
                    tel[i].in_air)


async def _camera_and_gimbal(fleet: SimFleet, system: object, tel: TelemetryAsync) -> None:
    cam = CameraAsync(system)
    gim = GimbalAsync(system)
    cams = (await until(cam.subscribe_camera_list(), lambda c: bool(c.cameras), 8.0,
                        "camera discovered", cam.camera_list)).cameras
    assert cams[0].component_id == 100
    gimbals = (await until(gim.subscribe_gimbal_list(), lambda g: bool(g.gimbals), 8.0,
                           "gimbal discovered", gim.gimbal_list)).gimbals
    attitudes = gim.subscribe_attitude()  # subscribed before the command: no update missed
    await gim.set_angles(gimbals[0].gimbal_id, 0.0, -45.0, 0.0, GimbalMode.YAW_FOLLOW,
                         SendMode.ONCE)
    await until(attitudes, lambda a: abs(a.euler_angle_forward.pitch_deg + 45.0) < 0.1, 3.0,
                "gimbal reported at -45")
    assert fleet.vehicle(2).true_state().gimbal_pitch_rad == pytest.approx(
        math.radians(-45.0), abs=1e-3)
    got: asyncio.Queue = asyncio.Queue()

    async def listen() -> None:
        async for info in cam.subscribe_capture_info():
            await got.put(info)

    task = asyncio.ensure_future(listen())
    try:
        await asyncio.sleep(0)  # the generator's first step subscribes (as sim_helpers.until)
        pos = await tel.position()
        await cam.take_photo(100)
        info = await asyncio.wait_for(got.get(), 5.0)
    finally:
        task.cancel()
    assert info.is_success and info.index == 0
    assert info.position.latitude_deg == pytest.approx(pos.latitude_deg, abs=2e-6)
    assert info.position.longitude_deg == pytest.approx(pos.longitude_deg, abs=2e-6)
    assert info.position.relative_altitude_m == pytest.approx(3.0, abs=0.6)
    assert info.attitude_euler_angle.pitch_deg == pytest.approx(-45.0, abs=1.0)
    assert fleet.vehicle(2).true_state().images_captured == 1


def _not(value: object) -> bool:
    return not value


async def _mode_is(tel: TelemetryAsync, mode: FlightMode, timeout_s: float, what: str,
                   min_alt: float | None = None) -> None:
    """Until the vehicle reports ``mode`` (and then a relative altitude >= ``min_alt``)."""
    await until(tel.subscribe_flight_mode(), lambda m: m == mode, timeout_s, what,
                tel.flight_mode)
    if min_alt is not None:
        await until(tel.subscribe_position(), lambda p: p.relative_altitude_m >= min_alt,
                    timeout_s, what, tel.position)


async def _disarmed(tel: TelemetryAsync, timeout_s: float, what: str) -> None:
    await until(tel.subscribe_armed(), _not, timeout_s, what, tel.armed)


@pytest.mark.timeout(GUARD_SCALE * 60)
def test_link_drop_offboard_loss_hold_and_operator_switch() -> None:
    """A link drop stops heartbeats for its duration; offboard loss -> the configured Hold."""
    base = free_base_port(1)
    with SimFleet(_specs(1), base_port=base, seed=1, params=QUICK) as fleet:
        asyncio.run(_link_drop(fleet, base))
        assert not fleet.errors


async def _link_drop(fleet: SimFleet, base: int) -> None:
    m, systems = await connect(base, 1)
    try:
        await _link_drop_scenario(fleet, systems[1])
    finally:
        m.destroy()


async def _link_drop_scenario(fleet: SimFleet, s: object) -> None:
    tel, act, off, par = TelemetryAsync(s), ActionAsync(s), OffboardAsync(s), ParamAsync(s)
    await until(tel.subscribe_health(), lambda h: bool(h.is_armable), 10.0, "health", tel.health)
    await par.set_param_int("COM_OBL_RC_ACT", 5)
    await act.set_takeoff_altitude(3.0)
    v = fleet.vehicle(1)
    t_written = v.t  # the navigator takes it at its next parameter update (as above)
    await wait_for(fleet, lambda: v.t > t_written + NAV_PARAM_INTERVAL_S, 10.0,
                   "a navigator parameter update")
    await act.arm()
    await act.takeoff()
    await _mode_is(tel, FlightMode.HOLD, 15.0, "hover", min_alt=2.6)
    await _stream_then_start(off, PositionNedYaw(0.0, 0.0, -3.0, 0.0))
    await _mode_is(tel, FlightMode.OFFBOARD, 3.0, "offboard")
    v.link_drop(2.0)
    with v.lock:  # the vehicle sends under its lock: nothing is half sent
        sent0, t_drop = v.link.sent, v.t

    await wait_for(fleet, lambda: v.t >= t_drop + 1.0, 30.0, "1 s of simulated time")
    with v.lock:
        assert v.link.sent == sent0 and v.link.dropped  # nothing leaves while the link is down
    await wait_for(fleet, lambda: v.link.sent > sent0, 30.0, "link back after the drop")
    # setpoints stopped arriving for 2 s > COM_OF_LOSS_T: Hold, and it stays in Hold
    await _mode_is(tel, FlightMode.HOLD, 15.0, "hold after offboard loss")
    assert v.true_state().mode is Px4Mode.LOITER and v.true_state().failsafe == "offboard loss"
    await sim_seconds(fleet, 1, 0.5)  # and stays there
    assert await tel.flight_mode() == FlightMode.HOLD
    # back to offboard on request (MAVSDK stopped streaming when it saw Hold: stream again),
    # then an operator switch to Position is kept
    await _stream_then_start(off, PositionNedYaw(0.0, 0.0, -3.0, 0.0))
    await _mode_is(tel, FlightMode.OFFBOARD, 3.0, "offboard again")
    v.operator_mode("posctl")
    await _mode_is(tel, FlightMode.POSCTL, 3.0, "operator position mode")
    await sim_seconds(fleet, 1, 1.2)
    assert await tel.flight_mode() == FlightMode.POSCTL  # MAVSDK still streams; no return
    await off.stop()
    await act.land()
    await _disarmed(tel, 20.0, "landed and disarmed")


async def _stream_then_start(off: OffboardAsync, sp: PositionNedYaw) -> None:
    """PX4's offboard entry as fleet.mission.phases._start_offboard_streaming does it: a setpoint
    (MAVSDK re-sends it at 20 Hz) for more than a second, sent again right before ``start``; a
    denied start (a busy machine delayed the re-sends past COM_OF_LOSS_T, or the simulator
    skipped ahead) is retried once after streaming again."""
    for attempt in (1, 2):
        await off.set_position_ned(sp)
        await asyncio.sleep(OFFBOARD_STREAM_FIRST_S)
        await off.set_position_ned(sp)
        try:
            await off.start()
            return
        except OffboardError:
            if attempt == 2:
                raise
