"""Per-tick trajectory kinematics with precomputed coefficients (the setpoint thread's hot path).

``kinematics_at`` (fleet.stream.setpoints) is the reference: five evaluations through the
``Trajectory`` interface (position, velocity, acceleration, yaw, yaw rate), each a NumPy
segment search and Horner on small arrays: ~0.3 ms per vehicle and tick, most of it NumPy's
per-call overhead, and all of it with the GIL held. ``QuinticKinematics`` gives the same five
for a ``planner.traj.quintic.PiecewiseQuintic`` in one pass: the segment by ``bisect`` on a
Python list of start times, and per segment (computed once, on first use) the ascending
coefficients of the position and of its first two derivatives as Python floats, evaluated by
Horner in plain float arithmetic. Same clamping as the reference: mission time outside
[0, duration] is the end point at rest. Tested against the reference (tests/test_fly_units.py).
"""

from __future__ import annotations

import bisect
from typing import Any

import numpy as np

from fleet.stream.clock import ClockState
from planner.arrays import FloatArray

# (pos, vel, acc) ENU and (yaw, yaw rate), as kinematics_at returns them
Kinematics = tuple[FloatArray, FloatArray, FloatArray, float, float]
ROWS = 4  # x, y, z, yaw
ORDERS = 3  # position, velocity, acceleration


def _horner(c: list[float], x: float) -> float:
    out = 0.0
    for a in reversed(c):
        out = out * x + a
    return out


class QuinticKinematics:
    """``kinematics_at`` of one piecewise polynomial trajectory with arrays ``t0_s`` (m,),
    ``T_s`` (m,) and ascending ``coeffs`` (m, 4, n) (rows x, y, z, yaw), precomputed."""

    def __init__(self, traj: Any) -> None:
        self._t0 = [float(t) for t in np.asarray(traj.t0_s)]
        self._T = [float(t) for t in np.asarray(traj.T_s)]
        self._C = np.asarray(traj.coeffs, dtype=np.float64)
        if self._C.ndim != 3 or self._C.shape[:2] != (len(self._t0), ROWS):
            raise ValueError(f"coeffs must be (m, {ROWS}, n), got {self._C.shape}")
        self.duration_s = self._t0[-1] + self._T[-1]
        self._cache: dict[int, list[list[list[float]]]] = {}  # segment -> [order][row] coeffs

    @staticmethod
    def supports(traj: Any) -> bool:
        """True for a trajectory with the arrays this needs (PiecewiseQuintic)."""
        return all(hasattr(traj, a) for a in ("t0_s", "T_s", "coeffs"))

    def _segment(self, i: int) -> list[list[list[float]]]:
        seg = self._cache.get(i)
        if seg is None:
            c = self._C[i]
            n = c.shape[-1]
            seg = []
            for order in range(ORDERS):
                k = np.arange(order, n)
                fac = np.ones(n - order)
                for j in range(order):
                    fac *= k - j  # d^order/dt^order of t^k: k (k-1) ... (k-order+1)
                seg.append([[float(x) for x in c[r, order:] * fac] for r in range(ROWS)])
            self._cache[i] = seg
        return seg

    def at(self, state: ClockState) -> Kinematics:
        """(pos, vel, acc, yaw_rad, yaw_rate) at the clock state, plan ENU (as the reference)."""
        tau = min(max(state.tau_s, 0.0), self.duration_s)
        i = max(0, min(bisect.bisect_right(self._t0, tau) - 1, len(self._t0) - 1))
        u = min(max(tau - self._t0[i], 0.0), self._T[i])
        seg = self._segment(i)
        p = [_horner(seg[0][r], u) for r in range(ROWS)]
        pos = np.array(p[:3])
        if not 0.0 < state.tau_s < self.duration_s or tau < self._t0[0]:
            return pos, np.zeros(3), np.zeros(3), p[3], 0.0
        r, rd = state.rate, state.rate_dot
        d1 = [_horner(seg[1][k], u) for k in range(ROWS)]
        d2 = [_horner(seg[2][k], u) for k in range(3)]
        vel = np.array([d1[0] * r, d1[1] * r, d1[2] * r])
        rr = r * r
        acc = np.array([d2[k] * rr + d1[k] * rd for k in range(3)])
        return pos, vel, acc, p[3], d1[3] * r
