"""The simulated fleet (px4_sih profile) flown over real pymavlink and compared with what PX4
v1.16 SIH was measured to do (fleet/sim/profiles.py): phase events, their order and durations,
landed_state sequence, mode after disarm, heartbeat period, acks and status texts.

``check_px4_like`` holds the stated tolerances; tests/test_sim_fidelity_px4.py applies the same
check to a recording of real PX4 SIH and compares the two recordings with each other.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from fleet.params import SimParams
from fleet.sim import SimFleet, sim_specs_for
from planner.params import GeoOrigin

sys.path.insert(0, str(Path(__file__).parent))
from sim_helpers import free_base_port
from sim_scenario import (
    LOITER_MAIN_SUB,
    OffboardRecord,
    Record,
    fly_offboard_loss_land,
    fly_takeoff_land,
)

TAKEOFF_ALT_M = 10.0
SIM_SPEED = 4.0  # autopilot seconds per ground second: the recording is in autopilot time
HEARTBEAT_TOL_S = 1.1  # a mode shows in the next 1 Hz heartbeat
#: the last setpoint's autopilot time is that of the answer to a parameter read sent right
#: behind it (sim_scenario.setpoint_at); PX4 answers reads from its parameter queue, so on a
#: loaded machine the answer lags the setpoint: 0.988 s were measured from a 1.0 s
#: COM_OF_LOSS_T at load 10 (2026-12-24), i.e. >= 12 ms of lag; 0.1 s of it is allowed
ANSWER_LAG_TOL_S = 0.1
#: measured on PX4 SIH, 10 m takeoff (command -> event, s) and the tolerance of the comparison;
#: "Takeoff detected" came 1.0-2.0 s after the command in six runs here, 1.9 s in the ULog;
#: landed_state 2 at 11.2-11.9 s (10.8 s once, 2026-12-23, the suite beside two busy loops;
#: 12.18 s once, 2026-12-24, a clean-clone CI at load ~10: the range 10.8-12.2 s, seen through
#: EXTENDED_SYS_STATE's 0.2 s period), LOITER in the heartbeat at 12.0 s
PX4_TAKEOFF_S = {"landed_state 3": (1.5, 0.6), "mode 4/3": (12.0, 0.75 + HEARTBEAT_TOL_S),
                 "landed_state 2": (11.5, 0.75)}
#: landing from 10 m (LAND -> event, s, on PX4's own clock): PX4 SIH gave 18.4 / 19.5 / 22.8 /
#: 22.9 / 24.2 / 27.0 s to landing detected and 21.0 / 21.7 / 25.4 / 27.0 / 29.8 s to disarmed in
#: its runs here (README: 22-26 s from 10-16 m; 27.0 / 29.8 s in a CI run with other tests beside
#: it; 18.4 / 21.0 s in a CI run of 2026-12-23; 18.28 s to landing detected in another, idle);
#: the expectation is the middle of that range (18.28-27.0 s) and the tolerance half of it plus
#: 0.5 s, PX4's own spread: this checks that the build still lands like this, not to the second
LAND_TOL_S = 4.85
PX4_LAND_S = {"landed_state 4": (0.1, 0.3), "landed_state 1": (22.65, LAND_TOL_S),
              "disarmed": (25.4, LAND_TOL_S + HEARTBEAT_TOL_S)}
PX4_TEXTS = ("Armed by external command", f"Using default takeoff altitude: {TAKEOFF_ALT_M:.1f} m",
             "Takeoff detected", "Landing at current position", "Landing detected",
             "Disarmed by landing")


def _durations_ok(events: list[tuple[float, str]], want: dict[str, tuple[float, float]],
                  rec: Record) -> list[str]:
    bad = []
    for name, (t_want, tol) in want.items():
        t = rec.t(events, name)
        if not abs(t - t_want) <= tol:
            bad.append(f"{name} at {t:.2f} s, PX4 SIH {t_want} +- {tol} s")
    return bad


def check_px4_like(rec: Record) -> list[str]:
    """What in ``rec`` differs from the PX4 SIH measurements beyond the stated tolerances."""
    bad = _durations_ok(rec.takeoff_events, PX4_TAKEOFF_S, rec)
    bad += _durations_ok(rec.land_events, PX4_LAND_S, rec)
    if rec.landed_states != [1, 3, 2, 4, 1]:
        bad.append(f"landed_state sequence {rec.landed_states}")
    if rec.mode_after_disarm != LOITER_MAIN_SUB:
        bad.append(f"mode after disarm {rec.mode_after_disarm}")
    names = rec.names(rec.takeoff_events)
    if names.index("landed_state 3") > names.index("landed_state 2"):
        bad.append(f"takeoff events out of order: {names}")
    gaps = np.diff(rec.heartbeats_s)
    if len(gaps) < 20 or gaps.min() < 0.5 or abs(np.median(gaps) - 1.0) > 0.1:
        bad.append(f"heartbeat gaps {gaps.min():.2f}..{gaps.max():.2f} s, not 1 Hz")
    texts = [t.strip() for t in rec.statustexts]
    bad += [f"no STATUSTEXT {t!r}" for t in PX4_TEXTS if t not in texts]
    if {c: rec.acks.get(c) for c in (400, 22, 21)} != {400: 0, 22: 0, 21: 0}:
        bad.append(f"acks {rec.acks}")
    return bad


def fly_sim(speed: float = SIM_SPEED) -> Record:
    base = free_base_port(1)
    with SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=base, seed=5,
                  params=SimParams(), speed=speed) as fleet:
        rec = fly_takeoff_land(base, TAKEOFF_ALT_M, timeout_s=150.0, speed=speed)
        assert not fleet.errors
    return rec


def test_sim_px4_sih_profile_over_pymavlink_matches_px4_facts() -> None:
    rec = fly_sim()
    assert check_px4_like(rec) == []
    assert 9.0 <= rec.healthy_from_start_s <= 11.0  # PX4 SIH: ~10 s after boot
    assert 2.0 <= rec.healthy_s <= 4.0  # ~3 s of heartbeats before it is healthy


def check_offboard_px4_like(rec: OffboardRecord) -> list[str]:
    """The offboard scenario against PX4 SIH (exchange reference section 6, README)."""
    bad = []
    if rec.takeoff_text != "Using default takeoff altitude: 2.5 m":
        bad.append(f"MIS_TAKEOFF_ALT written < 1 s after another write was used: "
                   f"{rec.takeoff_text!r}")
    # SIH: 1.06-1.09 s on the wire (1.07 s in this scenario on PX4); the last setpoint is
    # stamped with the autopilot time of the answer to a read sent behind it, which may lag it
    # (ANSWER_LAG_TOL_S); the simulator's 1.06 s itself is checked in virtual time
    # (tests/test_sim_fidelity.py)
    if not 1.0 - ANSWER_LAG_TOL_S <= rec.loss_to_failsafe_s <= 1.5:
        bad.append(f"offboard loss failsafe after {rec.loss_to_failsafe_s:.2f} s")
    if rec.failsafe_mode != (3, 0):
        bad.append(f"failsafe mode {rec.failsafe_mode}, not POSCTL")
    if not rec.resume_to_offboard_s <= HEARTBEAT_TOL_S:  # ~20 ms, seen in the next heartbeat
        bad.append(f"OFFBOARD {rec.resume_to_offboard_s:.2f} s after the resume")
    if rec.mode_after_disarm != (6, 0) or rec.system_status_after_disarm != 0:
        bad.append(f"after landing: mode {rec.mode_after_disarm}, system_status "
                   f"{rec.system_status_after_disarm} (PX4: OFFBOARD, 0)")
    if rec.arm_in_offboard_result == 0:
        bad.append("armed in OFFBOARD without setpoints")
    if rec.offboard_disarmed_result != 0 or rec.arm_after_hold_result != 0:
        bad.append(f"OFFBOARD disarmed {rec.offboard_disarmed_result}, arm after Hold "
                   f"{rec.arm_after_hold_result}")
    return bad


def fly_sim_offboard(speed: float = SIM_SPEED / 2) -> OffboardRecord:  # streams: load-proof
    base = free_base_port(1)
    with SimFleet(sim_specs_for(np.zeros((1, 3)), GeoOrigin()), base_port=base, seed=6,
                  params=SimParams(), speed=speed) as fleet:
        rec = fly_offboard_loss_land(base, timeout_s=150.0, speed=speed)
        assert not fleet.errors
    return rec


def test_sim_offboard_loss_mode_after_landing_and_param_latency_over_pymavlink() -> None:
    assert check_offboard_px4_like(fly_sim_offboard()) == []
