"""The tracking correction's updates from the mission's state (fleet.stream.setpoint_correction,
``FlightTolerances.tracking_correction``): called by the safety-monitor loop (fleet.mission.
watch) once per period, on the event loop.

Per vehicle with a plan generator:
- it integrates (``TrackingCorrection.update``) while the vehicle streams the plan, in the air,
  its link up, and the mission clock runs at full rate (started, no pause asked for, rate 1),
  with the error ``plan(tau at the sample's time) - sample`` of a position sample at most
  ``tracking_correction_max_age_s`` old (older: no error, the correction only leaks);
- it fades (``release``) while the vehicle streams the plan at less than full rate (a pause or a
  resume ramping the clock), so a paused vehicle settles on the planned point itself;
- it is reset to zero otherwise (not streaming the plan: Hold, return legs, a mode change, a
  stall's Hold, landing; or the link lost, or on the ground).
The correction object is made on first use and kept on the generator (``SetpointGenerator.
correction``), which adds it to the plan's position setpoints; a generator replaced by
another (a recovery) starts with none.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from fleet.mission.vehicle_run import StreamMode
from fleet.stream.setpoint_correction import TrackingCorrection

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore
    from fleet.params import FlightTolerances

#: a clock rate at least this is "full rate" (the clock's rate is exactly 1.0 between ramps)
FULL_RATE = 0.999


def make_correction(tol: FlightTolerances) -> TrackingCorrection:
    return TrackingCorrection(tol.tracking_correction_gain_per_s, tol.tracking_correction_max_m,
                              tol.tracking_correction_leak_s,
                              tol.tracking_correction_release_s, tol.tracking_correction_p)


def update_corrections(m: MissionCore) -> None:
    """One update of every vehicle's correction (see the module docstring)."""
    if not m.tol.tracking_correction:
        return
    now = m.clock.now_s()
    clock = m.clock
    full_rate = (clock.started and not clock.paused
                 and clock.state_at(now).rate >= FULL_RATE)
    for vid, r in m.runs.items():
        gen = r.generator
        if gen is None:
            continue
        corr = gen.correction
        if corr is None:
            if r.stream != StreamMode.PLAN:
                continue
            corr = gen.correction = make_correction(m.tol)
        v = m.vehicles[vid]
        if r.stream != StreamMode.PLAN or not v.link_ok or not v.in_air:
            corr.reset()
            continue
        if not full_rate:
            corr.release(now)
            continue
        age = v.age_s("position_velocity_ned")
        pv = v.pos_vel_enu()
        if pv is None or not age <= m.tol.tracking_correction_max_age_s:
            corr.update(now, None)
            continue
        traj = gen.trajectory
        tau = clock.state_at(now - age).tau_s
        if not 0.0 < tau < traj.duration_s:
            corr.release(now)
            continue
        corr.update(now, traj.position(tau) - pv[0])
