"""The simulated PX4 autopilot stepped directly (no network): modes, offboard rules, failsafes."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import QUIET, airborne, make_autopilot, pos_sp, run

from fleet.params import SimParams
from fleet.sim import Px4Mode, Setpoint, px4


def test_boot_then_armable_and_disarmed_in_loiter() -> None:
    ap, _ = make_autopilot(SimParams(boot_s=2.0, gps_noise_m=0.0, gust_std_mps2=0.0))
    assert not ap.prearm_ok() and ap.system_status() == px4.STATE_UNINIT
    assert ap.arm(True) == px4.RESULT_TEMPORARILY_REJECTED
    run(ap, 2.1)
    assert ap.prearm_ok() and ap.system_status() == px4.STATE_STANDBY
    assert ap.mode is Px4Mode.LOITER and ap.mode.custom_mode == 50593792
    assert px4.base_mode(ap.mode, False) == 0x1D and px4.base_mode(ap.mode, True) == 0x9D
    assert Px4Mode.OFFBOARD.custom_mode == 393216 and px4.base_mode(Px4Mode.OFFBOARD, True) == 0x91


def test_takeoff_hold_land_and_auto_disarm() -> None:
    ap, texts = make_autopilot()
    airborne(ap, 4.0)
    assert ap.mode is Px4Mode.LOITER and ap.in_air
    assert ap.body.state.pos_ned[2] == pytest.approx(-4.0, abs=0.35)
    assert ap.arm(False) == px4.RESULT_TEMPORARILY_REJECTED  # not landed
    assert "Disarming denied: not landed" in texts
    run(ap, 3.0)
    assert ap.body.state.pos_ned[2] == pytest.approx(-4.0, abs=0.15)  # hold keeps altitude
    assert ap.set_mode(Px4Mode.LAND) == 0
    assert ap.landed_state == px4.LANDED_LANDING
    run(ap, 4.0)
    vz = ap.body.state.vel_ned[2]
    assert vz == pytest.approx(0.7, abs=0.1)  # MPC_LAND_SPEED near the ground
    run(ap, 4.0)
    assert ap.landed and ap.armed  # landing detected, disarm 2 s later
    run(ap, 2.2)
    assert not ap.armed and ap.mode is Px4Mode.LOITER


def test_offboard_refused_without_stream_but_accepted_disarmed() -> None:
    ap, _ = make_autopilot()
    run(ap, 1.0)
    # Measured PX4 nuance: OFFBOARD accepted while disarmed with no setpoints ...
    assert ap.set_mode(Px4Mode.OFFBOARD) == 0
    assert ap.system_status() == px4.STATE_UNINIT and not ap.prearm_ok()
    # ... and arming is then refused until setpoints flow.
    assert ap.arm(True) == px4.RESULT_TEMPORARILY_REJECTED
    run(ap, 0.5, pos_sp(0, 0, -2))
    assert ap.arm(True) == 0
    ap2, _ = make_autopilot()
    airborne(ap2)
    assert ap2.set_mode(Px4Mode.OFFBOARD) == px4.RESULT_TEMPORARILY_REJECTED
    run(ap2, 0.6, pos_sp(0, 0, -3))
    assert ap2.set_mode(Px4Mode.OFFBOARD) == px4.RESULT_TEMPORARILY_REJECTED  # < 1 s
    run(ap2, 0.6, pos_sp(0, 0, -3))
    assert ap2.set_mode(Px4Mode.OFFBOARD) == 0


def _offboard(ap_alt: float = 5.0, **over: float):  # type: ignore[no-untyped-def]
    ap, texts = make_autopilot(overrides=over)
    airborne(ap, ap_alt)
    run(ap, 1.2, pos_sp(0, 0, -ap_alt))
    assert ap.set_mode(Px4Mode.OFFBOARD) == 0
    run(ap, 0.5, pos_sp(0, 0, -ap_alt))
    return ap, texts


def test_offboard_loss_position_fallback_sinks_and_returns() -> None:
    ap, texts = _offboard()
    run(ap, 0.9)  # last setpoint 0.95 s ago: not yet (COM_OF_LOSS_T = 1 s)
    assert ap.mode is Px4Mode.OFFBOARD
    run(ap, 0.15)
    assert ap.mode is Px4Mode.POSCTL and ap.failsafe == "offboard loss"
    assert ap.system_status() == px4.STATE_CRITICAL
    assert any("Failsafe activated" in t for t in texts)
    z0 = ap.body.state.pos_ned[2]
    run(ap, 2.0)
    assert ap.body.state.pos_ned[2] - z0 == pytest.approx(1.4, abs=0.35)  # sinks ~0.7 m/s
    run(ap, 0.1, pos_sp(0, 0, -5))
    assert ap.mode is Px4Mode.OFFBOARD and ap.failsafe is None  # back by itself


@pytest.mark.parametrize(("act", "mode"), [(5, Px4Mode.LOITER), (4, Px4Mode.LAND),
                                           (3, Px4Mode.RTL)])
def test_offboard_loss_configured_action_latches(act: int, mode: Px4Mode) -> None:
    ap, _ = _offboard(COM_OBL_RC_ACT=act, RTL_RETURN_ALT=8.0)
    run(ap, 1.2)
    assert ap.mode is mode
    run(ap, 1.2, pos_sp(0, 0, -5))
    assert ap.mode is mode  # "on mode change or disarm": a new DO_SET_MODE is needed
    assert ap.set_mode(Px4Mode.OFFBOARD) == 0
    assert ap.mode is Px4Mode.OFFBOARD


def test_offboard_tracks_position_and_velocity_within_limits() -> None:
    ap, _ = _offboard(5.0)
    # ramp north at 3 m/s with feed-forward
    dt = 0.01
    errs = []
    for k in range(700):
        t = k * dt
        if k % 5 == 0:
            ap.on_setpoint(Setpoint(pos_ned=np.array([3.0 * t, 0.0, -5.0]),
                                    vel_ned=np.array([3.0, 0.0, 0.0]),
                                    acc_ned=np.zeros(3), yaw_rad=math.pi / 2))
        ap.step(dt)
        if t > 5.0:
            errs.append(abs(ap.body.state.pos_ned[0] - 3.0 * t))
    assert max(errs) < 0.2
    assert ap.body.state.yaw_rad == pytest.approx(math.pi / 2, abs=0.05)
    # a far target: speed capped at MPC_XY_VEL_MAX, climb at MPC_Z_VEL_MAX_UP, tilt <= 45 deg
    vmax = tilt = 0.0
    for k in range(800):
        if k % 5 == 0:
            ap.on_setpoint(pos_sp(500.0, 0.0, -40.0))
        ap.step(dt)
        s = ap.body.state
        vmax = max(vmax, math.hypot(s.vel_ned[0], s.vel_ned[1]))
        tilt = max(tilt, abs(s.pitch_rad), abs(s.roll_rad))
        assert -s.vel_ned[2] <= 3.0 * 1.1  # MPC_Z_VEL_MAX_UP, small overshoot
    assert 11.0 < vmax <= 12.3
    assert math.degrees(tilt) <= 45.5


def _north_speed_after(seconds: float, **over: float) -> float:
    """North speed (m/s) ``seconds`` after a 3 m/s velocity-only setpoint (no feed-forward)."""
    ap, _ = _offboard(5.0, **over)
    run(ap, seconds, Setpoint(vel_ned=np.array([3.0, 0.0, 0.0]), pos_ned=np.array(
        [math.nan, math.nan, -5.0])))
    return float(ap.body.state.vel_ned[0])


def test_feed_forward_parameters_describe_the_dynamics() -> None:
    """SIH_KDV / SIH_MASS and MPC_XY_VEL_D_ACC (what the fleet's feed-forward reads) say "no
    drag, no D term" by default, and a written value is what the dynamics then do."""
    ap, _ = make_autopilot()
    assert (ap.store.get("SIH_KDV"), ap.store.get("MPC_XY_VEL_D_ACC")) == (0.0, 0.0)
    assert ap.store.get("SIH_MASS") > 0
    free = _north_speed_after(0.6)
    assert _north_speed_after(0.6, SIH_KDV=0.0, SIH_MASS=5.0) == pytest.approx(free)
    dragged = _north_speed_after(0.6, SIH_KDV=2.0, SIH_MASS=1.0)
    damped = _north_speed_after(0.6, MPC_XY_VEL_D_ACC=0.5)
    assert dragged < free - 0.1 and damped < free - 0.1


def test_slow_and_drift_faults() -> None:
    ap, _ = _offboard(5.0)
    ap.speed_factor = 0.25
    run(ap, 6.0, pos_sp(100.0, 0.0, -5.0))
    assert math.hypot(*ap.body.state.vel_ned[:2]) <= 3.0 * 1.1  # 12 * 0.25, small overshoot
    ap2, _ = _offboard(5.0)
    ap2.drift_vel_ned = np.array([0.0, 1.0, 0.0])
    run(ap2, 3.0, pos_sp(0.0, 0.0, -5.0))
    assert ap2.body.state.pos_ned[1] > 2.0  # the controller does not see the drift


def test_gps_loss_lands_without_position() -> None:
    ap, _ = _offboard(5.0)
    ap.set_gps(False)
    run(ap, 0.1, pos_sp(0, 0, -5))
    assert ap.mode is Px4Mode.LAND and ap.failsafe == "gps loss"
    assert not ap.health_ok()
    run(ap, 12.0, pos_sp(0, 0, -5))
    assert ap.landed


@pytest.mark.parametrize(("act", "mode"), [(2, Px4Mode.LAND), (1, Px4Mode.RTL),
                                           (0, Px4Mode.OFFBOARD)])
def test_low_battery_action(act: int, mode: Px4Mode) -> None:
    ap, texts = _offboard(5.0, COM_LOW_BAT_ACT=act)
    ap.battery.set_pct(6.0)
    run(ap, 0.2, pos_sp(0, 0, -5))
    assert ap.mode is mode
    assert "Critical battery level" in texts


def test_operator_switch_is_user_intent() -> None:
    ap, _ = _offboard(5.0)
    assert ap.set_mode(Px4Mode.POSCTL, by_operator=True) == 0
    run(ap, 2.0, pos_sp(10, 0, -5))  # setpoints keep coming: PX4 stays where the operator put it
    assert ap.mode is Px4Mode.POSCTL
    assert abs(ap.body.state.pos_ned[0]) < 0.5 and ap.body.state.pos_ned[2] == pytest.approx(
        -5.0, abs=0.2)


def test_data_link_loss_action() -> None:
    ap, _ = _offboard(5.0, NAV_DLL_ACT=1, COM_DL_LOSS_T=2)
    ap.on_gcs_heartbeat()
    run(ap, 2.5, pos_sp(0, 0, -5))  # setpoints but no GCS heartbeat
    assert ap.mode is Px4Mode.LOITER and ap.failsafe == "data link loss"


def test_rtl_climbs_returns_and_lands() -> None:
    ap, _ = _offboard(5.0, RTL_RETURN_ALT=8.0)
    run(ap, 4.0, pos_sp(15, 0, -5))
    assert ap.set_mode(Px4Mode.RTL) == 0
    top = 0.0
    for _ in range(40):
        run(ap, 1.0)
        top = max(top, -ap.body.state.pos_ned[2])
        if not ap.armed:
            break
    assert top == pytest.approx(8.0, abs=0.6)
    assert not ap.armed and np.hypot(*ap.body.state.pos_ned[:2]) < 1.5


def test_seeded_noise_is_deterministic() -> None:
    noisy = SimParams(boot_s=0.5)

    def fly(seed: int) -> np.ndarray:
        ap, _ = make_autopilot(noisy, seed)
        airborne(ap, 3.0)
        run(ap, 2.0)
        return ap.body.state.pos_ned.copy()

    a, b, c = fly(1), fly(1), fly(2)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_battery_drains_only_armed() -> None:
    ap, _ = make_autopilot(QUIET)
    run(ap, 5.0)
    assert ap.battery.remaining_pct == 100.0
    airborne(ap, 3.0)
    assert ap.battery.remaining_pct < 100.0


def test_takeoff_in_the_air_climbs_from_where_it_is_and_kill_falls() -> None:
    ap, _ = make_autopilot()
    airborne(ap, 3.0)
    ap.store.set("MIS_TAKEOFF_ALT", 6.0)
    assert ap.takeoff(float("nan"), 0.0) == 0
    run(ap, 0.3)
    assert ap.body.state.pos_ned[2] < -2.8  # no dip towards the ground
    run(ap, 4.0)
    assert ap.mode is Px4Mode.LOITER and ap.body.state.pos_ned[2] == pytest.approx(-6.0, abs=0.4)
    assert ap.arm(False, force=True) == 0  # kill
    run(ap, 1.5)
    assert ap.body.state.pos_ned[2] == 0.0 and not ap.armed


def test_low_battery_on_the_ground_blocks_arming() -> None:
    ap, texts = make_autopilot()
    run(ap, 1.0)
    ap.battery.set_pct(5.0)
    run(ap, 0.1)
    assert ap.arm(True) == px4.RESULT_TEMPORARILY_REJECTED
    assert any("low battery" in t for t in texts)
    ap.battery.set_pct(90.0)
    run(ap, 0.1)
    assert ap.arm(True) == 0
