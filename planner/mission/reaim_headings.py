"""The heading row of a re-aimed trajectory (planner.mission.reaim_captures, yaw offsets).

When the re-aiming pass gives a photo another heading than the planned yaw row has at its time,
the yaw row is planned again; the xyz rows (positions, velocities, accelerations) stay exactly
as they were, so mission time, length and the energy of the flight do not change.

The new row turns rest to rest between consecutive photos (``turn_coeffs``: ``y0 + d (10 s^3 -
15 s^4 + 6 s^5)``, peak rate 1.875 |d| / T, C2 with zero rate and acceleration at every photo:
the camera is not turning when it fires), holds the first photo's heading before it and the
last one's after it. The pass only pairs photos whose turn keeps the peak below the yaw-rate
limit, and the result is checked (``check_limits``) by the plan check like any trajectory.
The segments are the union of the old xyz segments and the photo times: each piece's xyz
polynomial is the old segment's, re-expanded about the piece's start (exact up to float
rounding), its yaw polynomial the turn's, re-expanded the same way.

Array contracts: ``t0_s`` (m,), ``T_s`` (m,), ``coeffs`` (m, 4, 6) as PiecewiseQuintic;
captures with ``t_s`` and ``yaw_rad`` (radians clockwise from north, any wrap).
"""

from __future__ import annotations

from math import comb
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.frames import wrap_angle_rad
from planner.mission.track import turn_coeffs
from planner.traj.trajectory import PiecewiseQuintic

_MIN_PIECE_S = 1e-6  # shorter pieces (a photo at a segment junction) are merged away
_N_COEF = 6
_SHIFT = np.array([[comb(k, j) if k >= j else 0 for k in range(_N_COEF)]
                   for j in range(_N_COEF)], dtype=np.float64)  # (j, k) binomials


def shift_poly(c: FloatArray, s: float) -> FloatArray:
    """Coefficients (..., 6) of q(u) = p(u + s) for p with coefficients c (..., 6)."""
    powers = s ** np.clip(np.arange(_N_COEF)[None, :] - np.arange(_N_COEF)[:, None], 0, None)
    m = _SHIFT * powers  # m[j, k] = comb(k, j) s^(k - j) for k >= j
    return np.asarray(np.einsum("...k,jk->...j", c, m), dtype=np.float64)


def with_capture_headings(traj: PiecewiseQuintic, captures: list[Any]) -> PiecewiseQuintic:
    """``traj`` with a new yaw row through every capture's heading at its time (see the
    module docstring); captures in time order, at least one, within the trajectory."""
    if not captures:
        return traj
    t_cap = np.array([c.t_s for c in captures], dtype=np.float64)
    if np.any(np.diff(t_cap) <= 0):
        raise ValueError("with_capture_headings: captures must be in strictly increasing time")
    yaw = [float(captures[0].yaw_rad)]
    for c in captures[1:]:  # unwrapped: the shorter turn to the next heading
        yaw.append(yaw[-1] + float(wrap_angle_rad(float(c.yaw_rad) - yaw[-1])))
    t_start, t_end = float(traj.start_s), float(traj.duration_s)
    t_old = np.asarray(traj.t0_s, dtype=np.float64)
    edges = np.unique(np.concatenate([t_old, [t_end], t_cap]))
    edges = edges[(edges >= t_start) & (edges <= t_end)]
    keep = np.concatenate([[True], np.diff(edges) > _MIN_PIECE_S])
    edges = edges[keep]
    edges[-1] = t_end
    old_c = np.asarray(traj.coeffs, dtype=np.float64)
    n = edges.size - 1
    out = np.zeros((n, 4, _N_COEF))
    for i in range(n):
        a = float(edges[i])
        k = int(np.clip(np.searchsorted(t_old, a + _MIN_PIECE_S, side="right") - 1, 0,
                        t_old.size - 1))
        out[i, :3] = shift_poly(old_c[k, :3], a - float(t_old[k]))
        j = int(np.searchsorted(t_cap, a + _MIN_PIECE_S, side="right") - 1)  # last photo <= a
        if j < 0 or j == t_cap.size - 1:  # before the first photo / after the last: hold
            out[i, 3, 0] = yaw[0] if j < 0 else yaw[-1]
            continue
        turn = turn_coeffs(yaw[j], yaw[j + 1] - yaw[j], float(t_cap[j + 1] - t_cap[j]))
        out[i, 3] = shift_poly(turn, a - float(t_cap[j]))
    return PiecewiseQuintic(edges[:-1], np.diff(edges), out)


__all__ = ["shift_poly", "with_capture_headings"]
