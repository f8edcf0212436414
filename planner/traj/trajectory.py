"""Piecewise quintic trajectories: THE trajectory interface of reconfleet (paper eq. 11, 13).

A trajectory is a list of contiguous segments ``Segment(t0_s, T_s, coeffs (4, 6))``; rows are
x, y, z (metres, plan ENU) and yaw (radians clockwise from north, unwrapped); at mission time
``t = t0 + tau`` (0 <= tau <= T) a row's value is ``sum(c_i tau^i)``. Outside its time span a
trajectory holds still: before the start it sits at its start point, after the end it stays at
rest at its end point (position held, every derivative 0) - the plan ends every vehicle at rest
above its launch point, and separation after the end is defined the same way.

Construction (``min_jerk_through``): the minimum-jerk curve through waypoints with given segment
times is a quintic spline (Euler-Lagrange: x^(6) = 0 on each segment). We parametrise each
segment as a quintic Hermite patch of the knot states (p, v, a) at both ends; the jerk energy of a
patch is a quadratic form ``z^T H(T) z`` of its six knot values, so the total energy is a banded
quadratic in the knot states. Minimising it over the free states (interior velocities and
accelerations, free end states, free yaw knots) with the fixed ones (waypoints, start and end
states) is one symmetric positive definite, block-tridiagonal linear solve (dense for small
systems, ``scipy.linalg.solveh_banded`` for large ones) - no QP. The result is C2 by construction
(C4 at interior knots for the free states, which is the minimum-jerk optimum).

Time allocation: each segment gets a first time from its horizontal distance / v_xy, climb / v_up,
descent / v_down, sqrt(distance / a_max) and yaw change / yaw rate (rest-to-rest factors 1.875
and 5.77 on segments that start or end at rest; no segment shorter than a third of its
neighbours, since a short segment next to a long one makes the spline overshoot). Then the spline
is solved and every segment's time-scale ratio - the largest of horizontal speed / v_xy, climb /
v_up, descent / v_down, sqrt(|a| / a_max), |yaw rate| / yaw-rate limit, sampled at 16 intervals
per segment - is compared with ``limits.alloc_target`` (0.97: the margin covers the sampling
error). Offending segments (and a little their neighbours) are stretched by their ratio while
that helps, then all segments are scaled together (exact for rest-to-rest: speeds go as 1/k,
accelerations as 1/k^2); clearly slow segments are tightened (twice at most) when feasible. A
fixed start state already near a limit may be exceeded by 2 %, never beyond 0.99 of the limit.
If nothing works (a moving start state that no quintic can undo within the limits, e.g. climbing
at 1.5 m/s towards a target below with a 1 m/s descent limit) ``TrajectoryLimitError`` is raised;
from rest it always succeeds. ``max_*`` and ``check_limits`` compute the maxima exactly from
polynomial roots. Yaw is a row of the same spline, so the heading equals the waypoint's yaw
exactly at its knot (capture) time; the yaw rate is part of the allocation (time is stretched,
the heading is never missed).

Extension (``extend(traj, ...)``): new segments start from the end state (p, v, a, yaw,
yaw rate, yaw acceleration) of the existing trajectory, so the result is C2 and the old segments
are untouched (or the last r are re-solved with ``resolve_last=r``); by default the new end has
a free velocity, zero acceleration and a steady heading. About 0.3-0.6 ms per call here.

Energy: ``jerk_energy()`` is eq. 13 in closed form (xyz only). For the search's W1 = exp(b1 dJ)
use ``normalised_energy`` = J / J_ref, where ``reference_jerk_energy(limits)`` is J of a
rest-to-rest straight 10 m horizontal move at the limits (T = max(1.875 D / v_xy,
sqrt(5.7735 D / a_max)), J = 720 D^2 / T^5; 16.1 m^2/s^5 with the default limits), so one
search leg costs O(1).
"""

from __future__ import annotations

from planner.traj.build import extend, min_jerk_through, unwrap_yaw, with_yaw, yaw_profile
from planner.traj.polynomials import poly_max_unit
from planner.traj.quintic import (
    N_COEFF,
    ROWS,
    PiecewiseQuintic,
    Segment,
    TrajectoryLimitError,
    TrajState,
    concatenate,
    hold,
    normalised_energy,
    reference_jerk_energy,
)

__all__ = [
    "N_COEFF", "ROWS", "PiecewiseQuintic", "Segment", "TrajState", "TrajectoryLimitError",
    "concatenate", "extend", "hold", "min_jerk_through", "normalised_energy", "poly_max_unit",
    "reference_jerk_energy", "unwrap_yaw", "with_yaw", "yaw_profile",
]
