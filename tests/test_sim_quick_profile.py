"""The simulator's ``quick`` timing profile (fleet.sim.profiles), the one the real-time flights
over MAVSDK use: quicker than ``fast`` at boot, takeoff and landing, and still PX4's sequence
(boot -> armable -> TAKEOFF -> LOITER at the altitude -> LAND -> landing detected -> disarmed
COM_DISARM_LAND later)."""

from __future__ import annotations

import math

from sim_helpers import make_autopilot

from fleet.params import SimParams
from fleet.sim import Autopilot, Px4Mode
from fleet.sim.profiles import QUICK_CLIMB_MPS, QUICK_LAND_MPS

ALT_M = 10.0
DT_S = 0.01
GUARD_S = 60.0  # simulated seconds: a step count bound, not a timing assertion


def _until(ap: Autopilot, cond: object) -> float:
    """Step ``ap`` until ``cond()`` holds; returns the simulated seconds it took."""
    assert callable(cond)
    t = 0.0
    while not cond():
        ap.step(DT_S)
        t += DT_S
        assert t < GUARD_S
    return t


def _profile_times(profile: str, overrides: dict[str, float] | None = None,
                   **sim: float) -> dict[str, float]:
    ap, texts = make_autopilot(SimParams(timing_profile=profile, gps_noise_m=0.0,
                                         gust_std_mps2=0.0, **sim), overrides=overrides)
    out = {"boot": _until(ap, lambda: ap.booted)}
    assert ap.arm(True) == 0
    ap.store.set("MIS_TAKEOFF_ALT", ALT_M)
    assert ap.takeoff(math.nan, 0.0) == 0
    out["takeoff"] = _until(ap, lambda: ap.mode is Px4Mode.LOITER)
    assert -ap.body.state.pos_ned[2] > ALT_M - 0.5
    _until(ap, lambda: abs(ap.body.state.vel_ned[2]) < 0.1)  # settled on the altitude
    assert ap.set_mode(Px4Mode.LAND) == 0
    out["land_detected"] = _until(ap, lambda: ap.landed)
    assert ap.armed and "Landing detected" in texts
    out["disarmed"] = out["land_detected"] + _until(ap, lambda: not ap.armed)
    assert "Disarmed by landing" in texts
    return out


def test_quick_profile_is_quicker_than_fast_at_every_step_and_keeps_the_sequence() -> None:
    fast, quick = _profile_times("fast"), _profile_times("quick")
    for step in ("boot", "takeoff", "land_detected", "disarmed"):
        assert quick[step] < fast[step], (step, quick, fast)
    # climb and descent at the vertical speed limits (simulated time, not the wall clock)
    assert quick["takeoff"] < ALT_M / QUICK_CLIMB_MPS + 1.0, quick
    assert quick["land_detected"] < ALT_M / QUICK_LAND_MPS + 1.0, quick
    # the disarm still waits COM_DISARM_LAND (2 s) after the landing
    assert quick["disarmed"] - quick["land_detected"] > 1.9, quick


def test_climb_and_land_rate_overrides_with_the_vertical_speed_limits_raised() -> None:
    """SimParams.climb_mps / land_mps (tests whose subject is not the takeoff or landing), with
    the vehicle's MPC_Z_VEL_MAX_UP / _DN raised to match (the dynamics clamp to those): about
    twice as fast up and down in simulated time, the same sequence."""
    quick = _profile_times("quick")
    limits = {"MPC_Z_VEL_MAX_UP": 2 * QUICK_CLIMB_MPS, "MPC_Z_VEL_MAX_DN": 2 * QUICK_LAND_MPS}
    brisk = _profile_times("quick", limits, climb_mps=2 * QUICK_CLIMB_MPS,
                           land_mps=2 * QUICK_LAND_MPS)
    assert brisk["takeoff"] < ALT_M / (2 * QUICK_CLIMB_MPS) + 1.0 < quick["takeoff"], brisk
    assert brisk["land_detected"] < ALT_M / (2 * QUICK_LAND_MPS) + 1.0 < quick["land_detected"]
    assert brisk["disarmed"] - brisk["land_detected"] > 1.9, brisk  # COM_DISARM_LAND still
