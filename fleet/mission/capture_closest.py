"""A virtual capture at the closest approach to its viewpoint (``FlightTolerances.
virtual_capture_window_s``) instead of at its planned time.

A virtual camera (none on the vehicle: PX4 SIH) fires at the capture's planned time
(fleet.mission.captures). The vehicle is then wherever its tracking left it: along the path and
across it. The along-track part is a matter of when: a camera that fires when the vehicle is
closest to the viewpoint removes it and leaves the cross-track part. So the capture waits
until ``window_s`` of mission time after the planned time has passed, then takes, within

    [t_plan - window_s, t_plan + window_s]
    and  >= the vehicle's previous capture's time + ``camera_min_interval_s``
    and  <= the next capture's planned time - ``camera_min_interval_s``

(the camera's shortest interval holds between this capture and both neighbours, and the next
one can still fire at its planned time), the time at which the recorded pose (the telemetry
samples, interpolated: ``VehicleLink.pos_vel_enu_at``) is nearest the viewpoint, searched on a
grid of ``GRID_STEP_S``. This is what a distance-triggered camera with no trigger latency would
do; it uses the poses recorded up to the window's end, as the planned-time capture uses those
around its time. An empty window (the neighbours too close) keeps the planned time.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from fleet.link.protocol import VehicleLink
from planner.arrays import FloatArray

GRID_STEP_S = 0.01  # the search grid (s): 0.04 m of travel at 4 m/s, a distance error << 1 mm


def capture_window_tau(t_plan_s: float, window_s: float, prev_tau_s: float | None,
                       next_plan_s: float | None, min_interval_s: float
                       ) -> tuple[float, float] | None:
    """The mission-time window ``(lo, hi)`` of a capture planned at ``t_plan_s`` (see the
    module docstring), or None when it is empty or ``window_s`` is 0."""
    if window_s <= 0:
        return None
    lo, hi = t_plan_s - window_s, t_plan_s + window_s
    if prev_tau_s is not None:
        lo = max(lo, prev_tau_s + min_interval_s)
    if next_plan_s is not None:
        hi = min(hi, next_plan_s - min_interval_s)
    return (lo, hi) if lo <= hi else None


def closest_time(vehicle: VehicleLink, target_enu: FloatArray, t0_s: float, t1_s: float,
                 step_s: float = GRID_STEP_S
                 ) -> tuple[float, tuple[FloatArray, FloatArray]] | None:
    """The time in ``[t0_s, t1_s]`` (the link's clock) at which ``vehicle``'s recorded pose is
    nearest ``target_enu`` ((3,) m plan ENU), with that pose (pos, vel ENU); None when no pose
    is recorded there."""
    n = max(1, int(np.ceil((t1_s - t0_s) / step_s)))
    best: tuple[float, float, tuple[FloatArray, FloatArray]] | None = None
    for t in np.linspace(t0_s, t1_s, n + 1):
        pv = vehicle.pos_vel_enu_at(float(t))
        if pv is None:
            continue
        d = float(np.linalg.norm(pv[0] - target_enu))
        if best is None or d < best[0]:
            best = (d, float(t), pv)
    return None if best is None else (best[1], best[2])


def closest_capture_time(vehicle: VehicleLink, target_enu: FloatArray,
                         window_tau: tuple[float, float],
                         time_of_tau: Callable[[float], float]
                         ) -> tuple[float, float, tuple[FloatArray, FloatArray]] | None:
    """(mission time, link time, pose) of the closest approach in the mission-time window
    ``window_tau``; None when no pose is recorded in it."""
    lo_s, hi_s = time_of_tau(window_tau[0]), time_of_tau(window_tau[1])
    got = closest_time(vehicle, target_enu, lo_s, hi_s)
    if got is None:
        return None
    t_s, pv = got
    # the mission time at t_s: linear between the window's ends (the clock runs at a constant
    # rate over a window of ~1 s unless a pause ramp falls in it; then this is within the
    # ramp's curvature, and the time is only reported)
    span = hi_s - lo_s
    u = (t_s - lo_s) / span if span > 0 else 0.0
    return window_tau[0] + u * (window_tau[1] - window_tau[0]), t_s, pv
