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

Extension (``PiecewiseQuintic.extend``): new segments start from the end state (p, v, a, yaw,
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

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.errors import PlanningError
from planner.params import VehicleLimits
from planner.polynomials import (
    deriv_coeffs,
    jerk_gram,
    poly_max_unit,
    poly_sq_sum,
    polyval,
    scale_to_unit,
)

N_COEFF = 6
ROWS = ("x", "y", "z", "yaw")
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)


class TrajectoryLimitError(PlanningError):
    """Time allocation could not make a trajectory respect the vehicle limits."""


@dataclass(frozen=True)
class Segment:
    """One quintic piece. coeffs: (4, 6) rows x, y, z, yaw; value at t0 + tau = sum c_i tau^i."""

    t0_s: float
    T_s: float
    coeffs: FloatArray


class TrajState(NamedTuple):
    """Kinematic state at one time: pos_enu/vel_enu/acc_enu (3,), yaw and its rate/accel."""

    pos_enu: FloatArray
    vel_enu: FloatArray
    acc_enu: FloatArray
    yaw_rad: float
    yaw_rate_rps: float
    yaw_acc_rps2: float


def reference_jerk_energy(limits: VehicleLimits | None = None, distance_m: float = 10.0) -> float:
    """J_ref: jerk energy of a rest-to-rest straight horizontal move of distance_m at the limits."""
    lim = limits or VehicleLimits()
    d = distance_m
    T = max(1.875 * d / lim.v_xy_mps, math.sqrt(5.773502691896258 * d / lim.a_max_mps2))
    return 720.0 * d * d / T**5


# ----------------------------------------------------------------------------- the trajectory

class PiecewiseQuintic:
    """Contiguous quintic segments; immutable. Arrays: t0_s (m,), T_s (m,), coeffs (m, 4, 6)."""

    __slots__ = ("_C", "_T", "_t0")

    def __init__(self, t0_s: ArrayLike, T_s: ArrayLike, coeffs: ArrayLike) -> None:
        t0 = np.array(t0_s, dtype=np.float64).reshape(-1)
        T = np.array(T_s, dtype=np.float64).reshape(-1)
        C = np.array(coeffs, dtype=np.float64)
        if t0.size == 0 or T.shape != t0.shape or C.shape != (t0.size, 4, N_COEFF):
            raise ValueError(f"trajectory: need t0 (m,), T (m,), coeffs (m, 4, 6) with m >= 1; "
                             f"got {t0.shape}, {T.shape}, {C.shape}")
        if not (np.all(np.isfinite(t0)) and np.all(np.isfinite(T)) and np.all(np.isfinite(C))):
            raise ValueError("trajectory: non-finite time or coefficient")
        if np.any(T <= 0):
            raise ValueError(f"trajectory: segment time must be > 0 (segment {int(np.argmin(T))})")
        ends = t0[:-1] + T[:-1]
        gap = np.abs(t0[1:] - ends)
        if gap.size and np.max(gap) > 1e-6 * max(1.0, float(np.max(np.abs(ends)))):
            raise ValueError(f"trajectory: segments not contiguous at segment "
                             f"{int(np.argmax(gap)) + 1}")
        for a in (t0, T, C):
            a.flags.writeable = False
        self._t0, self._T, self._C = t0, T, C

    @classmethod
    def _trusted(cls, t0: FloatArray, T: FloatArray, C: FloatArray) -> PiecewiseQuintic:
        """Internal: arrays already known to be valid (no copies, no checks)."""
        obj = cls.__new__(cls)
        for a in (t0, T, C):
            a.flags.writeable = False
        obj._t0, obj._T, obj._C = t0, T, C
        return obj

    def __reduce__(self) -> tuple[Any, ...]:  # pickles (worker processes) stay read-only
        return (PiecewiseQuintic, (self._t0, self._T, self._C))

    def __repr__(self) -> str:
        return (f"PiecewiseQuintic({self.n_segments} segments, t = {self.start_s:g} .. "
                f"{self.duration_s:g} s)")

    # -- basic accessors
    @property
    def t0_s(self) -> FloatArray:
        return self._t0

    @property
    def T_s(self) -> FloatArray:
        return self._T

    @property
    def coeffs(self) -> FloatArray:
        return self._C

    @property
    def n_segments(self) -> int:
        return int(self._t0.size)

    @property
    def start_s(self) -> float:
        return float(self._t0[0])

    @property
    def duration_s(self) -> float:
        """Mission time at which the trajectory ends (it starts at t = 0 in a plan)."""
        return float(self._t0[-1] + self._T[-1])

    @property
    def segments(self) -> list[Segment]:
        return [Segment(float(a), float(b), c.copy()) for a, b, c in
                zip(self._t0, self._T, self._C, strict=True)]

    def knot_times_s(self) -> FloatArray:
        return np.append(self._t0, self.duration_s)

    @classmethod
    def from_segments(cls, segments: Sequence[Segment]) -> PiecewiseQuintic:
        return cls([s.t0_s for s in segments], [s.T_s for s in segments],
                   [s.coeffs for s in segments])

    # -- evaluation
    def _eval(self, t_s: ArrayLike, order: int, rows: slice) -> FloatArray:
        t = np.asarray(t_s, dtype=np.float64)
        flat = t.reshape(-1)
        idx = np.clip(np.searchsorted(self._t0, flat, side="right") - 1, 0, self._t0.size - 1)
        tau = np.clip(flat - self._t0[idx], 0.0, self._T[idx])
        c = deriv_coeffs(self._C[idx, rows, :], order)
        out = polyval(c, tau[:, None])
        if order > 0:
            outside = (flat < self._t0[0]) | (flat > self.duration_s)
            out[outside] = 0.0
        return out.reshape((*t.shape, out.shape[-1]))

    def position(self, t_s: ArrayLike) -> FloatArray:
        """t_s (...) seconds -> (..., 3) metres ENU."""
        return self._eval(t_s, 0, slice(0, 3))

    def derivative(self, t_s: ArrayLike, order: int) -> FloatArray:
        """t_s (...) -> (..., 3): order 1 velocity m/s, 2 acceleration m/s^2, 3 jerk, ..."""
        if order < 0:
            raise ValueError("derivative order must be >= 0")
        return self._eval(t_s, order, slice(0, 3))

    def yaw(self, t_s: ArrayLike, order: int = 0) -> FloatArray:
        """t_s (...) -> (...) yaw (rad, clockwise from north, unwrapped) or its derivative."""
        return self._eval(t_s, order, slice(3, 4))[..., 0]

    def state_at(self, t_s: float) -> TrajState:
        p, v, a = (self._eval(t_s, k, slice(0, 4)) for k in range(3))
        return TrajState(p[:3], v[:3], a[:3], float(p[3]), float(v[3]), float(a[3]))

    def end_state(self) -> TrajState:
        """State at the end of the last segment (derivatives from its polynomial, not held 0)."""
        c = self._C[-1]
        T = float(self._T[-1])
        p, v, a = (polyval(deriv_coeffs(c, k), np.float64(T)) for k in range(3))
        return TrajState(p[:3], v[:3], a[:3], float(p[3]), float(v[3]), float(a[3]))

    def sample(self, dt_s: float) -> tuple[FloatArray, FloatArray]:
        """Uniform samples from start to end (end included): (t (n,), pos (n, 3))."""
        n = max(2, math.ceil((self.duration_s - self.start_s) / dt_s) + 1)
        t = np.linspace(self.start_s, self.duration_s, n)
        return t, self.position(t)

    # -- metrics
    def _unit(self, order: int, rows: slice) -> FloatArray:
        return scale_to_unit(deriv_coeffs(self._C[:, rows, :], order), self._T)

    def length_m(self) -> float:
        """Arc length: composite 8-point Gauss-Legendre, 8 sub-intervals per segment."""
        sub = 8
        s = ((np.arange(sub)[:, None] + (_GL_X[None, :] + 1) / 2) / sub).reshape(-1)
        w = np.tile(_GL_W / (2 * sub), sub)
        v = polyval(self._unit(1, slice(0, 3))[:, :, None, :], s[None, None, :])
        speed = np.sqrt(np.sum(v**2, axis=1))  # (m, q) in units of m per unit s
        return float(np.sum((speed @ w) * self._T))

    def jerk_energy(self) -> float:
        """Eq. 13: sum over x, y, z of integral (d^3 L / dt^3)^2 dt, closed form (m^2/s^5)."""
        q = jerk_gram(self._T)
        c = self._C[:, :3, :]
        return float(np.einsum("mki,mij,mkj->", c, q, c))

    def _max_norm(self, order: int) -> float:
        # _unit(order) is the order-th time derivative (SI units) as a polynomial in s = tau / T
        sq = poly_sq_sum(self._unit(order, slice(0, 3)))
        return math.sqrt(max(float(np.max(poly_max_unit(sq)[0])), 0.0))

    def max_speed_mps(self) -> float:
        return self._max_norm(1)

    def max_accel_mps2(self) -> float:
        return self._max_norm(2)

    def max_horizontal_speed_mps(self) -> float:
        v = self._unit(1, slice(0, 2))
        sq = poly_sq_sum(v)
        return math.sqrt(max(float(np.max(poly_max_unit(sq)[0])), 0.0))

    def max_vertical_speeds(self) -> tuple[float, float]:
        """(max climb m/s, max descent m/s), both >= 0."""
        vz = self._unit(1, slice(2, 3))[:, 0, :]
        return (max(float(np.max(poly_max_unit(vz)[0])), 0.0),
                max(float(np.max(poly_max_unit(-vz)[0])), 0.0))

    def max_yaw_rate_dps(self) -> float:
        w = self._unit(1, slice(3, 4))[:, 0, :]
        hi = float(np.max(poly_max_unit(w)[0]))
        lo = float(np.max(poly_max_unit(-w)[0]))
        return math.degrees(max(hi, lo, 0.0))

    def check_limits(self, limits: VehicleLimits, rtol: float = 1e-6) -> list[str]:
        """Exact check; returns the violated limits as readable strings (empty when valid)."""
        out = []
        climb, descent = self.max_vertical_speeds()
        for name, val, lim in (
            ("horizontal speed", self.max_horizontal_speed_mps(), limits.v_xy_mps),
            ("climb", climb, limits.v_up_mps), ("descent", descent, limits.v_down_mps),
            ("acceleration", self.max_accel_mps2(), limits.a_max_mps2),
            ("yaw rate", self.max_yaw_rate_dps(), limits.yaw_rate_dps),
        ):
            if val > lim * (1 + rtol):
                out.append(f"{name} {val:.3f} > {lim:g}")
        return out

    # -- plan-file format
    def to_dict(self) -> dict[str, Any]:
        return {"segments": [
            {"t0": float(a), "T": float(b), **{r: [float(v) for v in c[i]]
                                               for i, r in enumerate(ROWS)}}
            for a, b, c in zip(self._t0, self._T, self._C, strict=True)]}

    @classmethod
    def from_dict(cls, d: Any) -> PiecewiseQuintic:
        """Inverse of to_dict; raises ValueError naming the segment and field that is wrong."""
        if not isinstance(d, dict) or not isinstance(d.get("segments"), list):
            raise ValueError("trajectory: expected an object with a 'segments' list")
        segs = d["segments"]
        if not segs:
            raise ValueError("trajectory: 'segments' is empty")
        t0, T, C = [], [], []
        for k, s in enumerate(segs):
            if not isinstance(s, dict):
                raise ValueError(f"segment {k}: not an object")
            rows = []
            for key in ROWS:
                v = s.get(key)
                if not isinstance(v, list) or len(v) != N_COEFF:
                    raise ValueError(f"segment {k}: '{key}' must be a list of 6 coefficients")
                if not all(isinstance(x, int | float) and not isinstance(x, bool) for x in v):
                    raise ValueError(f"segment {k}: '{key}' has a non-number")
                rows.append(v)
            for key in ("t0", "T"):
                if not isinstance(s.get(key), int | float) or isinstance(s.get(key), bool):
                    raise ValueError(f"segment {k}: '{key}' missing or not a number")
            t0.append(s["t0"])
            T.append(s["T"])
            C.append(rows)
        return cls(t0, T, C)

    # -- composition
    def then(self, other: PiecewiseQuintic) -> PiecewiseQuintic:
        """Append ``other`` (its own times are shifted so that it starts at self's end)."""
        shift = self.duration_s - other.start_s
        return PiecewiseQuintic(np.concatenate([self._t0, other._t0 + shift]),
                                np.concatenate([self._T, other._T]),
                                np.concatenate([self._C, other._C]))

    def truncate_segments(self, n_keep: int) -> PiecewiseQuintic:
        """The first n_keep segments (1 <= n_keep <= n_segments)."""
        if not 1 <= n_keep <= self.n_segments:
            raise ValueError(f"n_keep must be 1..{self.n_segments}")
        return PiecewiseQuintic._trusted(self._t0[:n_keep], self._T[:n_keep], self._C[:n_keep])

    def extend(self, waypoints_enu: ArrayLike, *, yaw_rad: ArrayLike | None = None,
               v_end: ArrayLike | None = None, a_end: ArrayLike | None = (0.0, 0.0, 0.0),
               yaw_rate_end: float | None = 0.0, yaw_acc_end: float | None = 0.0,
               limits: VehicleLimits | None = None, resolve_last: int = 0) -> PiecewiseQuintic:
        """This trajectory followed by new segments through waypoints_enu (k, 3), C2 at the
        junction (the new part starts from the end state p, v, a, yaw, yaw rate, yaw accel).

        yaw_rad (k,) heading at each new waypoint (NaN or None = free). The end defaults to a free
        velocity with zero acceleration (the vehicle cruises on; pass v_end=(0,0,0) to stop) and
        a steady heading (yaw rate and yaw acceleration 0: the camera is not turning when the
        photo is taken, and the next extension does not inherit a turn near the rate limit).
        resolve_last=r re-solves the last r existing segments together with the new ones (their
        knots stay as waypoints, their times are re-allocated), for a smoother junction.
        """
        wp = _as_points(waypoints_enu, "waypoints_enu")
        ya = np.full(len(wp), np.nan) if yaw_rad is None else np.asarray(yaw_rad, float)
        if ya.shape != (len(wp),):
            raise ValueError(f"yaw_rad: expected ({len(wp)},), got {ya.shape}")
        r = int(np.clip(resolve_last, 0, self.n_segments - 1))
        base = self.truncate_segments(self.n_segments - r)
        if r:
            knots = self.knot_times_s()[-r:]
            wp = np.vstack([self.position(knots), wp])
            ya = np.concatenate([self.yaw(knots), ya])
        st = base.end_state()
        new = min_jerk_through(
            np.vstack([st.pos_enu, wp]), None, st.vel_enu, st.acc_enu, v_end, a_end, limits,
            yaw_rad=np.concatenate([[st.yaw_rad], ya]), yaw_rate0=st.yaw_rate_rps,
            yaw_acc0=st.yaw_acc_rps2, yaw_rate_end=yaw_rate_end, yaw_acc_end=yaw_acc_end,
            t_start_s=base.duration_s)
        return PiecewiseQuintic._trusted(np.concatenate([base._t0, new._t0]),
                                         np.concatenate([base._T, new._T]),
                                         np.concatenate([base._C, new._C]))


def concatenate(trajs: Sequence[PiecewiseQuintic]) -> PiecewiseQuintic:
    """Join trajectories end to start (each shifted to begin where the previous ends)."""
    if not trajs:
        raise ValueError("concatenate: no trajectories")
    out = trajs[0]
    for t in trajs[1:]:
        out = out.then(t)
    return out


def normalised_energy(traj: PiecewiseQuintic, limits: VehicleLimits | None = None) -> float:
    """J / J_ref (dimensionless), see reference_jerk_energy."""
    return traj.jerk_energy() / reference_jerk_energy(limits)


def hold(pos_enu: ArrayLike, yaw_rad: float, duration_s: float, t0_s: float = 0.0
         ) -> PiecewiseQuintic:
    """A one-segment trajectory at rest at pos_enu for duration_s (e.g. a hover)."""
    c = np.zeros((1, 4, N_COEFF))
    c[0, :3, 0] = _as_points(pos_enu, "pos_enu").reshape(3)
    c[0, 3, 0] = yaw_rad
    return PiecewiseQuintic([t0_s], [duration_s], c)


# Builders live in planner.trajectory_build; re-exported here so this stays the one interface.
from planner.trajectory_build import (  # noqa: E402
    _as_points,
    min_jerk_through,
    unwrap_yaw,
    with_yaw,
    yaw_profile,
)

__all__ = [
    "N_COEFF", "ROWS", "PiecewiseQuintic", "Segment", "TrajState", "TrajectoryLimitError",
    "concatenate", "hold", "min_jerk_through", "normalised_energy", "poly_max_unit",
    "reference_jerk_energy", "unwrap_yaw", "with_yaw", "yaw_profile",
]
