"""The simulated autopilot against what was measured on PX4 v1.16 SIH (shared/px4-sih README,
reference/px4-sih-mavlink-exchange.md, fleet/sim/profiles.py), in virtual time.

Stated tolerances: takeoff phases within TAKEOFF_TOL_S of the measurement, landing phases within
LAND_TOL_S of the measured range (PX4's own spread between runs is 2-4 s on landing).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

import numpy as np
import pytest

from fleet.params import SimParams
from fleet.sim import Autopilot, Battery, ParamStore, Px4Mode, Setpoint, px4

sys.path.insert(0, str(Path(__file__).parent))
from sim_helpers import airborne, make_autopilot, pos_sp, run

SIH = SimParams(gps_noise_m=0.0, gust_std_mps2=0.0)  # the default timing profile: px4_sih
TAKEOFF_TOL_S = 0.75
LAND_TOL_S = 1.0
#: takeoff altitude m -> command to LOITER s (README; 5 m: the ULog's LOITER at +8.4 s; 10 m:
#: landed_state 2 at 11.2-11.9 s and LOITER in the next heartbeat, five runs here)
MEASURED_TAKEOFF_S = {5.0: 8.4, 10.0: 11.8, 14.0: 15.2, 16.0: 17.2}
DT = 0.01


def _sih(params: SimParams = SIH, alt_m: float = 5.0, seed: int = 0) -> tuple[Autopilot, list]:
    texts: list[tuple[float, str]] = []
    holder: list[Autopilot] = []
    ap = Autopilot(params, ParamStore({"MIS_TAKEOFF_ALT": alt_m}), seed,
                   lambda sev, t: texts.append((holder[0].t, t)))
    holder.append(ap)
    return ap, texts


def _step_until(ap: Autopilot, cond: object, limit_s: float, states: list[int]) -> float:
    t0 = ap.t
    while not cond():  # type: ignore[operator]
        ap.step(DT)
        if ap.landed_state != states[-1]:
            states.append(ap.landed_state)
        assert ap.t - t0 < limit_s, f"not within {limit_s} s (mode {ap.mode})"
    return ap.t - t0


def _takeoff_land(alt_m: float) -> dict[str, float | list[int]]:
    ap, texts = _sih(alt_m=alt_m)
    states = [ap.landed_state]
    boot = _step_until(ap, ap.health_ok, 30.0, states)
    assert ap.arm(True) == px4.RESULT_ACCEPTED
    t0 = ap.t
    assert ap.takeoff(math.nan, 0.0) == px4.RESULT_ACCEPTED
    assert ap.mode is Px4Mode.TAKEOFF
    detect = _step_until(ap, lambda: not ap.landed, 5.0, states)
    loiter = detect + _step_until(ap, lambda: ap.mode is Px4Mode.LOITER, 40.0, states)
    assert -ap.body.state.pos_ned[2] == pytest.approx(alt_m, abs=0.8)  # NAV_MC_ALT_RAD
    run(ap, 1.0)
    assert ap.set_mode(Px4Mode.LAND) == px4.RESULT_ACCEPTED
    landed = _step_until(ap, lambda: ap.landed, 60.0, states)
    disarmed = landed + _step_until(ap, lambda: not ap.armed, 10.0, states)
    said = [t for _, t in texts]
    assert "Takeoff detected" in said and "Landing detected" in said
    assert "Disarmed by landing" in said
    assert ap.t - t0 > 0
    return {"boot": boot, "detect": detect, "loiter": loiter, "landed": landed,
            "disarmed": disarmed, "states": states}


@pytest.mark.parametrize("alt_m", [5.0, 10.0, 16.0])
def test_sih_takeoff_and_landing_profile(alt_m: float) -> None:
    r = _takeoff_land(alt_m)
    assert r["boot"] == pytest.approx(10.0, abs=0.05)  # healthy ~10 s after start
    assert 1.2 <= r["detect"] <= 1.9  # "Takeoff detected" 1.2-1.9 s after the command
    assert r["loiter"] == pytest.approx(MEASURED_TAKEOFF_S[alt_m], abs=TAKEOFF_TOL_S)
    assert r["states"] == [1, 3, 2, 4, 1]  # ground, takeoff, in air, landing, ground
    if alt_m == 5.0:  # from 5 m: 12.6-14 s to landing detected, disarm ~2 s later
        assert 12.6 - LAND_TOL_S <= r["landed"] <= 14.0 + LAND_TOL_S
        assert r["disarmed"] - r["landed"] == pytest.approx(2.2, abs=0.3)
    else:  # from 10 m: 21.7-27.4 s from LAND to disarmed in four runs here (README: 22-26 s
        # from 10-16 m); from higher up, plus the metres above MPC_LAND_ALT1 (10 m) at
        # MPC_Z_VEL_MAX_DN (1.5 m/s), which PX4 flies before its landing band
        above_s = max(alt_m - 10.0, 0.0) / 1.5
        assert 21.7 - LAND_TOL_S <= r["disarmed"] <= 27.0 + above_s + LAND_TOL_S


def test_fast_profile_keeps_the_quick_timing() -> None:
    ap, _ = make_autopilot()  # sim_helpers.QUIET: timing_profile "fast"
    run(ap, 0.6)
    assert ap.arm(True) == 0
    ap.store.set("MIS_TAKEOFF_ALT", 4.0)
    assert ap.takeoff(math.nan, 0.0) == 0
    run(ap, 4.5)  # 1 s spool-up, then MPC_TKO_SPEED 1.5 m/s
    assert ap.mode is Px4Mode.LOITER
    ap.set_mode(Px4Mode.LAND)
    run(ap, 10.0)
    assert ap.landed and not ap.armed


def test_mode_after_an_offboard_flight_stays_offboard_and_refuses_to_arm() -> None:
    ap, texts = make_autopilot()
    airborne(ap, 3.0)
    sp = pos_sp(0.0, 0.0, -3.0)
    run(ap, 1.5, sp)
    assert ap.set_mode(Px4Mode.OFFBOARD) == 0
    run(ap, 1.0, sp)
    assert ap.set_mode(Px4Mode.LAND) == 0  # the ground station lands it, and stops streaming
    run(ap, 15.0)
    assert ap.landed and not ap.armed
    assert ap.mode is Px4Mode.OFFBOARD  # PX4: back to the user intention, not Hold
    assert ap.system_status() == px4.STATE_UNINIT  # OFFBOARD disarmed without setpoints: 0
    assert ap.arm(True) == px4.RESULT_TEMPORARILY_REJECTED
    assert "Arming denied: offboard not available" in texts
    assert ap.set_mode(Px4Mode.LOITER) == 0  # e.g. Hold
    assert ap.arm(True) == 0


def test_mode_after_takeoff_and_land_without_offboard_is_loiter() -> None:
    ap, _ = make_autopilot()
    airborne(ap, 3.0)
    ap.set_mode(Px4Mode.LAND)
    run(ap, 12.0)
    assert not ap.armed and ap.mode is Px4Mode.LOITER


def test_takeoff_altitude_written_within_a_second_of_another_write_is_not_used() -> None:
    ap, texts = make_autopilot()
    run(ap, 2.0)
    ap.store.set("COM_OBL_RC_ACT", 5)  # the preflight's failsafe writes
    run(ap, 0.1)
    ap.store.set("COM_RCL_EXCEPT", 4)
    run(ap, 0.2)
    ap.store.set("MIS_TAKEOFF_ALT", 8.0)
    run(ap, 0.1)
    assert ap.store.get("MIS_TAKEOFF_ALT") == 8.0  # the parameter store has it...
    assert ap.arm(True) == 0
    assert ap.takeoff(math.nan, 0.0) == 0
    assert "Using default takeoff altitude: 2.5 m" in texts  # ...the navigator does not
    run(ap, 8.0)
    assert ap.mode is Px4Mode.LOITER
    assert -ap.body.state.pos_ned[2] == pytest.approx(2.5, abs=0.4)


def test_takeoff_altitude_written_a_second_after_the_last_update_is_used() -> None:
    ap, texts = make_autopilot()
    run(ap, 2.0)
    ap.store.set("COM_OBL_RC_ACT", 5)
    run(ap, 0.1)
    ap.store.set("COM_RCL_EXCEPT", 4)
    run(ap, 0.2)
    ap.store.set("MIS_TAKEOFF_ALT", 8.0)
    run(ap, 0.8)  # the navigator's next once-a-second slot has read it
    assert ap.arm(True) == 0
    assert ap.takeoff(math.nan, 0.0) == 0
    assert "Using default takeoff altitude: 8.0 m" in texts
    run(ap, 9.0)
    assert -ap.body.state.pos_ned[2] == pytest.approx(8.0, abs=0.4)


def _battery_run(b: Battery, seconds: float, armed: bool) -> None:
    for _ in range(round(seconds / 0.1)):
        b.step(0.1, armed, 2.0)


def test_one_write_after_a_quiet_spell_is_used_at_once() -> None:
    ap, texts = make_autopilot()
    run(ap, 3.0)
    ap.store.set("COM_OBL_RC_ACT", 5)
    run(ap, 0.2)
    ap.store.set("MIS_TAKEOFF_ALT", 6.0)  # the 2nd change after a quiet spell: copied at once
    assert ap.arm(True) == 0 and ap.takeoff(math.nan, 0.0) == 0
    assert "Using default takeoff altitude: 6.0 m" in texts


def test_sih_battery_drains_to_half_holds_and_refills() -> None:
    b = Battery(SimParams(battery_profile="sih"))
    assert b.voltage_v == pytest.approx(16.2)
    _battery_run(b, 15.0, armed=True)
    assert b.remaining_pct == pytest.approx(75.0, abs=1.0)
    _battery_run(b, 15.0, armed=True)
    assert b.remaining_pct == pytest.approx(50.0, abs=1.0)
    _battery_run(b, 30.0, armed=True)
    assert b.remaining_pct == pytest.approx(50.0)  # holds: never a failsafe threshold by itself
    assert b.voltage_v == pytest.approx(15.3)
    _battery_run(b, 8.0, armed=False)
    assert b.remaining_pct == pytest.approx(100.0)  # refilled within 8 s of disarm
    b.set_pct(12.0)  # the low_battery fault: stays there while armed
    _battery_run(b, 5.0, armed=True)
    assert b.remaining_pct == pytest.approx(12.0)


def test_realistic_battery_is_the_default_and_lasts() -> None:
    assert SimParams().battery_profile == "realistic"
    b = Battery(SimParams())
    _battery_run(b, 60.0, armed=True)
    assert 94.0 < b.remaining_pct < 97.0  # ~0.07 %/s: half an hour
    _battery_run(b, 10.0, armed=False)
    assert b.remaining_pct < 97.0  # no refill


def _offboard_flight(overrides: dict[str, float] | None = None) -> tuple[Autopilot, Setpoint]:
    ap, _ = make_autopilot(overrides=overrides)
    airborne(ap, 5.0)
    sp = pos_sp(0.0, 0.0, -5.0)
    run(ap, 1.5, sp)
    assert ap.set_mode(Px4Mode.OFFBOARD) == 0
    run(ap, 1.0, sp)
    return ap, sp


def test_offboard_loss_timing_sink_and_return() -> None:
    ap, sp = _offboard_flight()
    ap.on_setpoint(sp)
    t_last = ap.t
    while ap.mode is Px4Mode.OFFBOARD:
        ap.step(DT)
    assert 1.05 <= ap.t - t_last <= 1.09  # SIH: failsafe 1.06-1.09 s after the last setpoint
    assert ap.mode is Px4Mode.POSCTL and ap.intended_mode is Px4Mode.OFFBOARD
    assert ap.system_status() == px4.STATE_CRITICAL
    z0 = ap.body.state.pos_ned[2]
    run(ap, 4.0)
    assert (ap.body.state.pos_ned[2] - z0) / 4.0 == pytest.approx(0.7, abs=0.1)  # sinks
    ap.on_setpoint(sp)  # setpoints resume: OFFBOARD again without a new DO_SET_MODE
    ap.step(DT)
    assert ap.mode is Px4Mode.OFFBOARD and ap.failsafe is None


@pytest.mark.parametrize(("act", "mode", "clears"), [
    (1, Px4Mode.ALTCTL, True), (2, Px4Mode.STABILIZED, True), (5, Px4Mode.LOITER, False)])
def test_offboard_loss_actions_as_px4_documents(act: int, mode: Px4Mode, clears: bool) -> None:
    ap, sp = _offboard_flight({"COM_OBL_RC_ACT": act})
    run(ap, 1.2)
    assert ap.mode is mode and ap.failsafe == "offboard loss"
    run(ap, 0.2, sp)
    assert (ap.mode is Px4Mode.OFFBOARD) is clears  # Hold latches until a mode change


def test_home_altitude_varies_between_runs_only_in_the_sih_profile() -> None:
    alts = []
    for seed in range(16):
        ap, _ = _sih(seed=seed)
        run(ap, 10.1)
        assert ap.booted
        alts.append(float(ap.home_ned[2]))
    assert max(alts) - min(alts) > 0.25 and all(abs(a) <= 0.25 for a in alts)
    ap, _ = make_autopilot(SimParams(timing_profile="fast", gps_noise_m=0.0))
    run(ap, 3.1)
    assert np.all(ap.home_ned == 0.0)


def test_profile_overrides_and_bad_profile_name() -> None:
    ap, _ = make_autopilot(SimParams(boot_s=1.0))
    assert ap.timing.name == "px4_sih" and ap.timing.boot_s == 1.0
    with pytest.raises(ValueError, match="timing_profile"):
        SimParams(timing_profile="gazebo")  # type: ignore[arg-type]
