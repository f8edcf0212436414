"""Timing profiles of the simulated autopilot: how long boot, takeoff and landing take.

``px4_sih`` is what PX4 v1.16.0-dev SIH (shared/px4-sih, quadrotor, real time) showed to a
ground station (README of that build, the exchange reference, and our own pymavlink recording
of a 10 m takeoff and landing, tests/sim_scenario.py):
- silent for ~7 s after start (the startup scripts), then heartbeats with system_status 0 for
  ~3 s: healthy and armable ~10 s after start;
- takeoff: TAKEOFF at once, "Takeoff detected" (landed_state 3) 1.2-1.9 s after the command,
  lift-off ~3.8 s, a 1 s velocity ramp to ~1.23 m/s, braking at ~0.6 m/s^2 onto the altitude,
  LOITER within 0.8 m of it (NAV_MC_ALT_RAD): 5 / 10 / 14 / 16 m in ~7.7 / 11.8 / 15.0 /
  16.7 s (PX4: 8.4 s in the ULog for 5 m; landed_state 2 at 11.2-11.9 s for 10 m in five runs
  here; README 12.5 / 15.2 / 17.2 s for 10 / 14 / 16 m);
- landing: 1.5 m/s above 10 m (MPC_Z_VEL_MAX_DN), from ~1.0 m/s at 10 m down to ~0.52 m/s
  at 5 m (PX4's MPC_LAND_ALT1/ALT2 band; SIH sinks slower than PX4's nominal interpolation
  from 1.5 m/s and than MPC_LAND_SPEED 0.7: fitted to the four 10 m runs, 19.5-24.2 s to
  landing detected, mean ~22 s; the nominal band gave ~19 s), crawl at
  ~0.22 m/s below 1 m (MPC_LAND_ALT3 / MPC_LAND_CRWL with SIH's distance sensor), landing
  detected 2.3 s after touch-down, disarmed COM_DISARM_LAND (2 s) + 0.2 s later: from 5 m
  ~14.8 s to detection (README: 13-14 s), from 10 m ~21.9 s to detection (four runs here:
  19.5 / 22.9 / 24.2 / 22.8 s) and ~24 s to disarmed, from 16 m ~28 s (README: 22-26 s
  from 10-16 m);
- the home altitude (the estimate at arming) varies by ~0.5 m between runs.

``fast`` is the simulator's quick profile for tests whose subject is not takeoff or landing
timing: healthy after 3 s, 1 s spool-up, climb at MPC_TKO_SPEED, land at the MPC_LAND_ALT1/2
interpolation of MPC_Z_VEL_MAX_DN and MPC_LAND_SPEED, landing detected 1 s after touch-down,
no home jitter.

``quick`` is quicker still, for the end-to-end tests (real processes, real MAVSDK, real time)
whose subject is neither takeoff/landing timing nor PX4's speed profiles: healthy after 1 s,
0.3 s spool-up, climb at QUICK_CLIMB_MPS (PX4's default MPC_Z_VEL_MAX_UP, the limit the
dynamics clamp to anyway), land at QUICK_LAND_MPS all the way down (PX4's default
MPC_Z_VEL_MAX_DN, no slow band, no crawl), landing detected 0.3 s after touch-down, no home
jitter: a 10 m takeoff in ~3.7 s and landing in ~9 s to disarmed (COM_DISARM_LAND still
applies) instead of ~8 / ~20 s with ``fast``.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

from fleet.params import SimParams

UNINIT_S = 3.0  # PX4 SIH: heartbeats with system_status 0 for ~3 s before it is healthy
QUICK_CLIMB_MPS = 3.0  # quick profile: PX4's default MPC_Z_VEL_MAX_UP
QUICK_LAND_MPS = 1.5  # quick profile: PX4's default MPC_Z_VEL_MAX_DN


@dataclass(frozen=True)
class TimingProfile:
    """Boot, takeoff and landing timing; None speeds mean "the PX4 parameter's value"."""

    name: str
    boot_s: float  # start -> healthy (GPS, prearm checks pass)
    link_silent_s: float  # start -> first MAVLink message (then system_status 0 until boot_s)
    takeoff_detect_s: float | None  # command -> "Takeoff detected"; None: 0.3 m up
    liftoff_s: float  # takeoff command -> the climb starts
    climb_ramp_s: float  # climb velocity ramps from 0 over this
    climb_mps: float | None  # None: MPC_TKO_SPEED
    climb_brake_mps2: float  # deceleration onto the takeoff altitude (0: position control)
    takeoff_done_m: float  # LOITER once this close to the takeoff altitude
    land_slow_mps: float | None  # below MPC_LAND_ALT2; None: MPC_LAND_SPEED
    land_band_top_mps: float | None  # at the top of the ALT1-ALT2 band; None: MPC_Z_VEL_MAX_DN
    land_crawl_mps: float | None  # below land_crawl_alt_m; None: no crawl
    land_crawl_alt_m: float
    land_detect_s: float  # on the ground this long -> "Landing detected"
    disarm_extra_s: float  # added to COM_DISARM_LAND
    home_alt_jitter_m: float  # peak-to-peak spread of the altitude estimate's offset per run


PROFILES: dict[str, TimingProfile] = {
    "px4_sih": TimingProfile(
        name="px4_sih", boot_s=10.0, link_silent_s=7.0, takeoff_detect_s=1.6, liftoff_s=3.8,
        climb_ramp_s=1.0, climb_mps=1.23, climb_brake_mps2=0.6, takeoff_done_m=0.8,
        land_slow_mps=0.52, land_band_top_mps=1.0, land_crawl_mps=0.22, land_crawl_alt_m=1.0,
        land_detect_s=2.3,
        disarm_extra_s=0.2, home_alt_jitter_m=0.5),
    "fast": TimingProfile(
        name="fast", boot_s=3.0, link_silent_s=0.0, takeoff_detect_s=None, liftoff_s=1.0,
        climb_ramp_s=0.0, climb_mps=None, climb_brake_mps2=0.0, takeoff_done_m=0.3,
        land_slow_mps=None, land_band_top_mps=None, land_crawl_mps=None, land_crawl_alt_m=0.0,
        land_detect_s=1.0,
        disarm_extra_s=0.0, home_alt_jitter_m=0.0),
    "quick": TimingProfile(
        name="quick", boot_s=1.0, link_silent_s=0.0, takeoff_detect_s=None, liftoff_s=0.3,
        climb_ramp_s=0.0, climb_mps=QUICK_CLIMB_MPS, climb_brake_mps2=0.0, takeoff_done_m=0.3,
        land_slow_mps=QUICK_LAND_MPS, land_band_top_mps=QUICK_LAND_MPS, land_crawl_mps=None,
        land_crawl_alt_m=0.0, land_detect_s=0.3,
        disarm_extra_s=0.0, home_alt_jitter_m=0.0),
}


def timing_for(params: SimParams) -> TimingProfile:
    """The profile ``params.timing_profile`` with SimParams' explicit overrides applied."""
    prof = PROFILES[params.timing_profile]
    if params.boot_s is not None:
        prof = replace(prof, boot_s=params.boot_s, link_silent_s=max(
            0.0, min(prof.link_silent_s, params.boot_s - UNINIT_S)))
    if params.land_detect_s is not None:
        prof = replace(prof, land_detect_s=params.land_detect_s)
    if params.spool_up_s is not None:
        detect = prof.takeoff_detect_s
        prof = replace(prof, liftoff_s=params.spool_up_s, takeoff_detect_s=None if detect is None
                       else min(detect, params.spool_up_s))
    if params.climb_mps is not None:
        prof = replace(prof, climb_mps=params.climb_mps)
    if params.land_mps is not None:
        prof = replace(prof, land_slow_mps=params.land_mps, land_band_top_mps=params.land_mps,
                       land_crawl_mps=None)
    return prof
