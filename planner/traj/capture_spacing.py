"""The camera's shortest interval between a refit's viewpoint photos (planner.traj.refit).

A camera takes a photo at most every ``search.min_capture_interval_s`` (2 s, the Phantom 4 RTK's
shortest timed-shot interval). The refit's time allocation and re-timing (planner.traj.refit)
choose the knot times for speed and energy only, so two photographed knots could come closer
than that. ``space_capture_knots`` stretches the time between every two consecutive capture
knots (and between the track's last photo and the first capture knot) to at least the interval,
spreading the extra time evenly over the segments in between (times only grow, so speeds and
accelerations mostly fall; the result is checked against the limits exactly). Our choice: this
keeps every viewpoint photo (coverage) at the price of a little flight time; the alternative,
dropping a photo that comes too early, is only the fallback (planner.mission.legs) for when the
stretched spline breaks a limit or the search's own segments are flown.

``interval_clear`` is the one test "may the camera take a photo at t?" used by every capture
rule of the planner (a search's viewpoints, planner.mission.legs; the mid-segment photos,
planner.traj.refit.mid_captures; the re-aiming pass, planner.mission.reaim_captures): t is at
least the interval (less ``INTERVAL_SLACK_S`` of float round-off, finer than the plan check's
tolerance in planner.yardstick.evaluate, so what it accepts the check accepts) from every photo
time the vehicle already has.
"""

from __future__ import annotations

import bisect
import logging
import math
from collections.abc import Sequence

import numpy as np

from planner.arrays import FloatArray
from planner.params import VehicleLimits
from planner.traj.trajectory import PiecewiseQuintic

log = logging.getLogger(__name__)

# a gap this close to the interval counts as meeting it (the check's tolerance is finer)
_SLACK_S = 1e-4
# interval_clear: float round-off of a gap that meets the interval (stricter than the plan
# check's 1e-6 s, planner.yardstick.evaluate)
INTERVAL_SLACK_S = 1e-9


def interval_clear(photo_times_s: Sequence[float] | FloatArray, t_s: float,
                   interval_s: float) -> bool:
    """True when a photo at t_s is at least interval_s (less ``INTERVAL_SLACK_S``) from every
    photo time in photo_times_s (m,), ascending (one vehicle's photos; only the two neighbours
    of t_s in time are compared). False when t_s is closer to one of them."""
    i = bisect.bisect_left(photo_times_s, t_s)
    gap = interval_s - INTERVAL_SLACK_S
    return not any(abs(float(photo_times_s[j]) - t_s) < gap
                   for j in (i - 1, i) if 0 <= j < len(photo_times_s))


def stretched_times(T_s: FloatArray, capture_knots: list[int], t_start_s: float,
                    t_prev_capture_s: float | None, interval_s: float) -> FloatArray:
    """Segment times (n,) such that consecutive capture knots (indices into the n + 1 knots, the
    first knot at t_start_s) are at least interval_s apart, as is the first capture knot from
    t_prev_capture_s (None: no earlier photo). The segments between two knots too close are
    stretched by one common factor; a first capture knot too close to the previous photo is
    delayed by stretching the segments before it. Returns a new array (never shorter)."""
    T = np.asarray(T_s, dtype=np.float64).copy()
    t_prev = t_prev_capture_s
    k_prev = 0
    for k in sorted(capture_knots):
        knot_t = t_start_s + np.concatenate([[0.0], np.cumsum(T)])
        if t_prev is not None and k > k_prev:
            span = float(knot_t[k] - knot_t[k_prev])
            need = interval_s + _SLACK_S - float(knot_t[k] - t_prev)
            if need > 0 and span > 0:
                T[k_prev:k] *= (span + need) / span
                knot_t = t_start_s + np.concatenate([[0.0], np.cumsum(T)])
        t_prev, k_prev = float(knot_t[k]), k
    return T


def space_capture_knots(fit: PiecewiseQuintic, knots: FloatArray, yaws: FloatArray,
                        v0: FloatArray, v_end: FloatArray | None, t_prev_capture_s: float | None,
                        interval_s: float, limits: VehicleLimits) -> PiecewiseQuintic:
    """``fit`` through ``knots`` (n + 1, 3), refitted with its capture knots (finite ``yaws``
    (n + 1,) after the first, the track's own heading) at least ``interval_s`` apart (see the
    module docstring); ``fit`` itself when it already is, or when the stretched spline fails or
    breaks ``limits`` (the caller then drops a photo that comes too early)."""
    from planner.traj.trajectory import TrajectoryLimitError, min_jerk_through

    caps = [i for i in range(1, len(yaws)) if math.isfinite(float(yaws[i]))]
    if not caps:
        return fit
    T0 = np.asarray(fit.T_s, dtype=np.float64)
    t_start = float(fit.t0_s[0])
    T = stretched_times(T0, caps, t_start, t_prev_capture_s, interval_s)
    if np.allclose(T, T0, rtol=0.0, atol=1e-12):
        return fit
    knots_t = t_start + np.concatenate([[0.0], np.cumsum(T)])
    try:
        cand = min_jerk_through(knots, knots_t, v0, np.zeros(3), v_end, (0, 0, 0), yaw_rad=yaws)
    except (TrajectoryLimitError, ValueError) as err:
        log.debug("capture spacing: refit failed (%s)", err)
        return fit
    if cand.check_limits(limits):
        log.debug("capture spacing: the stretched spline breaks a limit")
        return fit
    return cand


__all__ = ["INTERVAL_SLACK_S", "interval_clear", "space_capture_knots", "stretched_times"]
