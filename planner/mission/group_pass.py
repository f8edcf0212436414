"""Where a vehicle flies for a surface group's task: a straight pass over the group (not in
the paper; planner.mission.group_rule).

Why not a ring of tasks around the group's standoff point (the rule's first form, 2026-12-24):
measured on demo with ``recon.group_stop`` (the tower roof's round, uav3), the search cannot fly
one. Every search node ends at cruise speed along its chord; a hop that turns by more than
about 15 deg at cruise breaks the acceleration limit at its natural duration, so
``fit_segments`` stretches it (a 27 deg turn over 8 m: 9.5 s instead of 2.2 s) and its
time-normalised jerk energy, what W1 prices, jumps about 1000-fold (2 m aside over 8 m: 780 m^2;
4 m aside: 782,000 m^2). The search's cheapest way to reverse is therefore a gentle arc of some
30 m radius. The ring's three tasks lie 10 m apart, each search needs ``min_views_per_task`` (3)
new views (at least 3 hops, 15-30 m), so every search overshoots its task and the next one is
behind the vehicle: the third search of that round flew 20 hops, 122 s, around the whole scene
at the task's height (south to (10, -20), east to (54, 4), back over the tower), and a search
that started inside its task's 12 m zone found no 3-view path back into it in 400 expansions.

So a short group gets one task, placed once its vehicle is known (``pass_exits``): the exit of
a straight pass over the group's standoff point in the direction the vehicle comes from. For a
roof (normal up) the pass runs on, ``group_pass_factor`` x ``group_task_standoff_m`` beyond the
standoff point; the task counts reached within the standoff of that exit, so the vehicle flies
over the roof without turning. For a wall only the along-wall part of the approach direction is
kept (the pass runs along the wall, shorter the more squarely the vehicle comes in; straight
at the wall: the task is the standoff point itself). A pass that does not cover the group
leaves it short, and the next round tasks it again from wherever its vehicle is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray

_MIN_APPROACH_M = 1e-6  # a vehicle this close to the standoff point (horizontally): no pass


def pass_exit(standoff_xyz: ArrayLike, normal: ArrayLike, from_xyz: ArrayLike,
              length_m: float) -> FloatArray:
    """(3,) metres ENU: the exit of the pass over ``standoff_xyz`` for a vehicle at
    ``from_xyz`` (module docstring): the standoff point moved by length_m along the horizontal
    approach direction with its component along the group's mean ``normal`` (3,, unit)
    removed; the height stays the standoff point's."""
    p = np.asarray(standoff_xyz, dtype=np.float64)
    n = np.asarray(normal, dtype=np.float64)
    u = np.zeros(3)
    u[:2] = p[:2] - np.asarray(from_xyz, dtype=np.float64)[:2]
    d = float(np.linalg.norm(u))
    if d < _MIN_APPROACH_M:
        return p.copy()
    u /= d
    n_h = np.array([n[0], n[1], 0.0])
    u -= float(u @ n_h) * n_h / max(float(n_h @ n_h), 1.0)  # a roof: n_h ~ 0, u unchanged
    return np.asarray(p + length_m * u, dtype=np.float64)


def pass_exits(standoff_xyz: ArrayLike, normals: ArrayLike, seqs: list[list[int]],
               starts_xyz: ArrayLike, length_m: float) -> FloatArray:
    """(k, 3) metres ENU: every task's ``pass_exit`` for the vehicle it goes to, each vehicle
    flying its sequence ``seqs`` (task indices) in order from its start (n, 3) and on from each
    exit. standoff_xyz, normals: (k, 3) the groups' standoff points and mean unit normals."""
    pts = np.asarray(standoff_xyz, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    out = pts.copy()
    for v, seq in enumerate(seqs):
        at = np.asarray(starts_xyz, dtype=np.float64)[v]
        for i in seq:
            out[i] = pass_exit(pts[i], nrm[i], at, length_m)
            at = out[i]
    return out


__all__ = ["pass_exit", "pass_exits"]
