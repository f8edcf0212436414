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

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike, NDArray

from planner.errors import PlanningError
from planner.frames import wrap_angle_rad
from planner.params import VehicleLimits

FloatArray = NDArray[np.float64]

N_COEFF = 6
ROWS = ("x", "y", "z", "yaw")
_SAMPLES_PER_SEGMENT = 16
_MAX_ALLOC_ITERS = 40
_LOCAL_ITERS = 6
_NEIGHBOUR_RATIO = 3.0
_HARD_RATIO = 0.99
_MAX_TOTAL_S = 3600.0  # a single built trajectory never needs longer than an hour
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


# ----------------------------------------------------------------------------- polynomials

def _ff(i: int, k: int) -> float:
    """Falling factorial i (i-1) ... (i-k+1)."""
    return float(math.prod(range(i - k + 1, i + 1))) if k <= i else 0.0


@functools.lru_cache(maxsize=64)
def _deriv_factors(n: int, order: int) -> FloatArray:
    return np.array([_ff(i + order, order) for i in range(n - order)])


def deriv_coeffs(c: FloatArray, order: int) -> FloatArray:
    """Coefficients (..., n) ascending -> coefficients of the order-th derivative (..., n)."""
    n = c.shape[-1]
    out = np.zeros_like(c)
    if order >= n:
        return out
    out[..., : n - order] = c[..., order:] * _deriv_factors(n, order)
    return out


def polyval(c: FloatArray, x: ArrayLike) -> FloatArray:
    """Horner: c (..., n) ascending, x broadcastable to c[..., 0] -> values."""
    x = np.asarray(x, dtype=np.float64)
    out = np.zeros(np.broadcast_shapes(c.shape[:-1], np.shape(x)))
    for i in range(c.shape[-1] - 1, -1, -1):
        out = out * x + c[..., i]
    return out


def poly_sq_sum(a: FloatArray) -> FloatArray:
    """a (P, K, n) -> coefficients (P, 2n-1) of sum_k a_k(s)^2."""
    p, _, n = a.shape
    out = np.zeros((p, 2 * n - 1))
    for i in range(n):
        out[:, i:i + n] += np.einsum("pk,pkj->pj", a[:, :, i], a)
    return out


def scale_to_unit(c: FloatArray, T: FloatArray) -> FloatArray:
    """Coefficients in tau over [0, T] (P, ..., n) -> in s = tau / T over [0, 1]."""
    n = c.shape[-1]
    pw = np.asarray(T, dtype=float).reshape((-1,) + (1,) * (c.ndim - 1)) ** np.arange(n)
    return c * pw


def poly_max_unit(c: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Exact maximum of each polynomial c (P, n) (ascending, in s) over s in [0, 1].

    Candidates are 0, 1/2, 1 and the real roots of the derivative (eigenvalues of the companion
    matrix, batched by effective degree); roots with a small imaginary part are kept (projected
    on the real axis and clipped) so double roots are never lost. Returns (max (P,), s_at (P,)).
    """
    c = np.atleast_2d(np.asarray(c, dtype=np.float64))
    p, n = c.shape
    d = c[:, 1:] * np.arange(1, n)
    scale = np.max(np.abs(d), axis=1, keepdims=True)
    sig = np.abs(d) > 1e-12 * np.maximum(scale, 1e-300)
    deg = np.where(sig.any(axis=1), n - 2 - np.argmax(sig[:, ::-1], axis=1), 0)
    cands = np.zeros((p, 3 + max(n - 2, 0)))
    cands[:, 1] = 0.5
    cands[:, 2] = 1.0
    for k in np.unique(deg):
        if k < 1:
            continue
        rows = np.nonzero(deg == k)[0]
        dk = d[rows, : k + 1]
        comp = np.zeros((rows.size, k, k))
        if k > 1:
            comp[:, 1:, :-1] = np.eye(k - 1)
        comp[:, :, -1] = -dk[:, :k] / dk[:, k:k + 1]
        ev = np.linalg.eigvals(comp)
        ok = np.abs(ev.imag) <= 1e-5 * (1.0 + np.abs(ev.real))
        ok &= np.isfinite(ev.real)
        cands[rows[:, None], 3 + np.arange(k)] = np.where(ok, np.clip(ev.real, 0.0, 1.0), 0.0)
    vals = polyval(c[:, None, :], cands)
    j = np.argmax(vals, axis=1)
    r = np.arange(p)
    return vals[r, j], cands[r, j]


def shift_coeffs(c: FloatArray, delta: FloatArray) -> FloatArray:
    """c (P, K, n) in tau -> coefficients in u = tau - delta (P,), i.e. p(u + delta)."""
    n = c.shape[-1]
    out = np.zeros_like(c)
    dl = np.asarray(delta, dtype=float)[:, None]
    for j in range(n):
        for i in range(j, n):
            out[..., j] += c[..., i] * (math.comb(i, j) * dl ** (i - j))
    return out


# ----------------------------------------------------------------------------- Hermite / energy

_HERM_K = np.array([[-10, -6, -1.5, 10, -4, 0.5], [15, 8, 1.5, -15, 7, -1],
                    [-6, -3, -0.5, 6, -3, 0.5]])
_HERM_P = -np.array([[3, 2, 1, 3, 2, 1], [4, 3, 2, 4, 3, 2], [5, 4, 3, 5, 4, 3]], dtype=float)
_KNOT_POW = np.array([0, 1, 2, 0, 1, 2], dtype=float)


def hermite_matrix(T: FloatArray) -> FloatArray:
    """(m,) segment times -> (m, 6, 6) map from [p0, v0, a0, p1, v1, a1] to c0..c5."""
    T = np.asarray(T, dtype=float).reshape(-1)
    m = np.zeros((T.size, 6, 6))
    m[:, 0, 0] = 1.0
    m[:, 1, 1] = 1.0
    m[:, 2, 2] = 0.5
    m[:, 3:, :] = _HERM_K * T[:, None, None] ** _HERM_P
    return m


def knot_energy_matrix(T: FloatArray) -> FloatArray:
    """(m,) -> (m, 6, 6) H with segment jerk energy z^T H z, z = [p0, v0, a0, p1, v1, a1].

    Time scaling: H(T) = T^-5 S H(1) S with S = diag(1, T, T^2, 1, T, T^2).
    """
    T = np.asarray(T, dtype=float).reshape(-1)
    sv = T[:, None] ** _KNOT_POW
    return _H1 * (sv[:, :, None] * sv[:, None, :]) / T[:, None, None] ** 5


def jerk_gram(T: FloatArray) -> FloatArray:
    """(m,) -> (m, 6, 6) Q with integral_0^T jerk^2 = c^T Q c for quintic coefficients c."""
    T = np.asarray(T, dtype=float)
    q = np.zeros((T.size, 6, 6))
    q[:, 3, 3] = 36 * T
    q[:, 3, 4] = q[:, 4, 3] = 72 * T**2
    q[:, 3, 5] = q[:, 5, 3] = 120 * T**3
    q[:, 4, 4] = 192 * T**3
    q[:, 4, 5] = q[:, 5, 4] = 360 * T**4
    q[:, 5, 5] = 720 * T**5
    return q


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


# ----------------------------------------------------------------------------- builders

def _as_points(p: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim == 1 and a.size == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite (n, 3) array, got shape {a.shape}")
    return a


def _vec3(v: ArrayLike | None, name: str) -> FloatArray | None:
    if v is None:
        return None
    a = np.asarray(v, dtype=np.float64).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected a finite 3-vector or None")
    return a


def unwrap_yaw(yaw_rad: ArrayLike) -> FloatArray:
    """Unwrap headings: each finite value moves by whole turns to within pi of the previous finite
    one (NaN entries, meaning free, are kept)."""
    y = np.array(yaw_rad, dtype=np.float64).reshape(-1)
    last = None
    for i in range(y.size):
        if np.isfinite(y[i]):
            if last is not None:
                y[i] = last + float(wrap_angle_rad(y[i] - last))
            last = float(y[i])
    return y


def _solve_knots(vals: FloatArray, fixed: NDArray[np.bool_], H: FloatArray) -> FloatArray:
    """Minimise sum z_i^T H_i z_i over the free knot states.

    vals (3n, R) knot states (p, v, a per knot; free entries ignored), fixed (3n,) bool mask
    shared by the R rows, H (m, 6, 6). Returns the completed (3n, R).
    """
    m = H.shape[0]
    nv = 3 * (m + 1)
    A = np.zeros((nv, nv))
    for i in range(m):
        A[3 * i:3 * i + 6, 3 * i:3 * i + 6] += H[i]
    free = ~fixed
    out = vals.copy()
    nf = int(free.sum())
    if nf == 0:
        return out
    rhs = -A[np.ix_(free, fixed)] @ vals[fixed]
    aff = A[np.ix_(free, free)]
    if nf <= 90:
        out[free] = np.linalg.solve(aff, rhs)
    else:
        u = 5
        ab = np.zeros((u + 1, nf))
        for k in range(u + 1):
            ab[u - k, k:] = np.diagonal(aff, k)
        out[free] = scipy.linalg.solveh_banded(ab, rhs)
    return out


@dataclass
class _Spec:
    P: FloatArray  # (n, 3)
    Y: FloatArray  # (n,) NaN = free
    v0: FloatArray
    a0: FloatArray
    v1: FloatArray | None
    a1: FloatArray | None
    w0: float
    wa0: float
    w1: float | None
    wa1: float | None


def _solve(spec: _Spec, T: FloatArray) -> FloatArray:
    """Coefficients (m, 4, 6) of the min-jerk spline for segment times T."""
    n = spec.P.shape[0]
    H = knot_energy_matrix(T)
    states = np.zeros((3 * n, 4))
    states[0::3, :3] = spec.P
    states[1, :3], states[2, :3] = spec.v0, spec.a0
    fx = np.zeros(3 * n, dtype=bool)
    fx[0::3] = True
    fx[1] = fx[2] = True
    if spec.v1 is not None:
        states[3 * n - 2, :3] = spec.v1
        fx[3 * n - 2] = True
    if spec.a1 is not None:
        states[3 * n - 1, :3] = spec.a1
        fx[3 * n - 1] = True
    fy = np.zeros(3 * n, dtype=bool)
    yfin = np.isfinite(spec.Y)
    fy[0::3] = yfin
    states[0::3, 3] = np.where(yfin, spec.Y, 0.0)
    states[1, 3], states[2, 3] = spec.w0, spec.wa0
    fy[1] = fy[2] = True
    if spec.w1 is not None:
        states[3 * n - 2, 3] = spec.w1
        fy[3 * n - 2] = True
    if spec.wa1 is not None:
        states[3 * n - 1, 3] = spec.wa1
        fy[3 * n - 1] = True
    if np.array_equal(fx, fy):
        states = _solve_knots(states, fx, H)
    else:
        states[:, :3] = _solve_knots(states[:, :3], fx, H)
        states[:, 3:] = _solve_knots(states[:, 3:], fy, H)
    # z per segment: knots i, i+1 -> (m, 6, 4)
    idx = 3 * np.arange(n - 1)[:, None] + np.arange(6)[None, :]
    z = states[idx]
    return np.einsum("mij,mjr->mri", hermite_matrix(T), z)


_M1 = hermite_matrix(np.ones(1))[0]
_H1 = _M1.T @ jerk_gram(np.ones(1))[0] @ _M1


def _state_ratio(v: FloatArray, a: FloatArray, w: ArrayLike, lim: VehicleLimits) -> FloatArray:
    """Time-scale ratio of states: v (..., 3), a (..., 3), w (...) yaw rate -> (...)."""
    w = np.asarray(w, dtype=np.float64)
    r = np.hypot(v[..., 0], v[..., 1]) / lim.v_xy_mps
    r = np.maximum(r, np.maximum(v[..., 2], 0) / lim.v_up_mps)
    r = np.maximum(r, np.maximum(-v[..., 2], 0) / lim.v_down_mps)
    r = np.maximum(r, np.sqrt(np.linalg.norm(a, axis=-1) / lim.a_max_mps2))
    return np.maximum(r, np.abs(w) / math.radians(lim.yaw_rate_dps))


_S = np.linspace(0.0, 1.0, _SAMPLES_PER_SEGMENT + 1)


def _segment_ratios(C: FloatArray, T: FloatArray, lim: VehicleLimits) -> FloatArray:
    """Sampled max over each segment of the time-scale ratio (1 = at a limit)."""
    pw = (T[:, None] * _S[None, :])[:, :, None] ** np.arange(N_COEFF)  # (m, q, 6)
    v = np.einsum("mri,mqi->mqr", deriv_coeffs(C, 1), pw)  # (m, q, 4)
    a = np.einsum("mri,mqi->mqr", deriv_coeffs(C[:, :3], 2), pw)
    r = _state_ratio(v[..., :3], a, v[..., 3], lim)
    return np.asarray(np.max(r, axis=1))


def _initial_times(spec: _Spec, lim: VehicleLimits) -> FloatArray:
    d = np.diff(spec.P, axis=0)
    dh = np.hypot(d[:, 0], d[:, 1])
    dz = d[:, 2]
    y = spec.Y
    dy = np.abs(np.diff(np.where(np.isfinite(y), y, np.nan)))
    dy = np.where(np.isfinite(dy), dy, 0.0)
    t_v = np.maximum.reduce([dh / lim.v_xy_mps, np.maximum(dz, 0) / lim.v_up_mps,
                             np.maximum(-dz, 0) / lim.v_down_mps,
                             dy / math.radians(lim.yaw_rate_dps)])
    dist = np.linalg.norm(d, axis=1)
    T = np.maximum.reduce([1.25 * t_v, 1.6 * np.sqrt(dist / lim.a_max_mps2),
                           np.full(dh.shape, lim.min_segment_s)])
    rest0 = not np.any(spec.v0) and not np.any(spec.a0)
    rest1 = spec.v1 is not None and not np.any(spec.v1)
    for k, rest in ((0, rest0), (len(T) - 1, rest1)):
        if rest:
            T[k] = max(T[k], 1.875 * t_v[k], math.sqrt(5.7735 * dist[k] / lim.a_max_mps2))
    return _smooth_times(np.asarray(T / lim.alloc_target))


def _smooth_times(T: FloatArray) -> FloatArray:
    """Raise short segments to at least 1/_NEIGHBOUR_RATIO of their neighbours' times: a short
    segment next to a long one makes the minimum-jerk spline overshoot in the long one."""
    T = T.copy()
    for _ in range(3):
        lo = np.zeros_like(T)
        lo[:-1] = np.maximum(lo[:-1], T[1:] / _NEIGHBOUR_RATIO)
        lo[1:] = np.maximum(lo[1:], T[:-1] / _NEIGHBOUR_RATIO)
        if np.all(lo <= T):
            break
        T = np.maximum(T, lo)
    return T


def min_jerk_through(waypoints_enu: ArrayLike, t_knots_s: ArrayLike | None = None,
                     v0: ArrayLike | None = None, a0: ArrayLike | None = None,
                     v_end: ArrayLike | None = (0.0, 0.0, 0.0),
                     a_end: ArrayLike | None = (0.0, 0.0, 0.0),
                     limits: VehicleLimits | None = None, *, yaw_rad: ArrayLike | None = None,
                     yaw_rate0: float = 0.0, yaw_acc0: float = 0.0,
                     yaw_rate_end: float | None = 0.0, yaw_acc_end: float | None = 0.0,
                     t_start_s: float = 0.0) -> PiecewiseQuintic:
    """Minimum-jerk C2 quintic spline through waypoints_enu (n >= 2, 3) metres ENU.

    t_knots_s (n,) absolute knot times, or None to allocate them from ``limits`` (default
    VehicleLimits()) starting at t_start_s; given knot times are used as they are (check them
    with ``check_limits``). v0/a0 (3,) start state (None = rest); v_end/a_end (3,) end state, None
    = free (natural boundary). yaw_rad (n,) heading at each waypoint, NaN = free (None: all free
    except the first, which is 0); it is unwrapped (shortest turns). Raises
    TrajectoryLimitError when the limits cannot be met (e.g. a start state beyond them).
    """
    P = _as_points(waypoints_enu, "waypoints_enu")
    n = P.shape[0]
    if n < 2:
        raise ValueError("min_jerk_through: need at least 2 waypoints")
    Y = np.full(n, np.nan) if yaw_rad is None else np.array(yaw_rad, dtype=float).reshape(-1)
    if Y.shape != (n,):
        raise ValueError(f"yaw_rad: expected ({n},), got {Y.shape}")
    if not np.isfinite(Y[0]):
        Y[0] = 0.0
    v0a = _vec3(v0, "v0")
    a0a = _vec3(a0, "a0")
    spec = _Spec(P, unwrap_yaw(Y), np.zeros(3) if v0a is None else v0a,
                 np.zeros(3) if a0a is None else a0a, _vec3(v_end, "v_end"),
                 _vec3(a_end, "a_end"), float(yaw_rate0), float(yaw_acc0),
                 None if yaw_rate_end is None else float(yaw_rate_end),
                 None if yaw_acc_end is None else float(yaw_acc_end))
    if t_knots_s is not None:
        tk = np.asarray(t_knots_s, dtype=float).reshape(-1)
        if tk.shape != (n,) or np.any(np.diff(tk) <= 0) or not np.all(np.isfinite(tk)):
            raise ValueError(f"t_knots_s: expected ({n},) strictly increasing finite times")
        T = np.diff(tk)
        return PiecewiseQuintic(tk[:-1], T, _solve(spec, T))
    lim = limits or VehicleLimits()
    C, T = _allocate(spec, lim)
    return PiecewiseQuintic._trusted(t_start_s + np.concatenate([[0.0], np.cumsum(T)[:-1]]),
                                     T.copy(), C)


def _allocate(spec: _Spec, lim: VehicleLimits) -> tuple[FloatArray, FloatArray]:
    """Iterative time allocation: stretch segments until every sampled ratio <= its threshold."""
    target = lim.alloc_target
    r0 = float(_state_ratio(spec.v0, spec.a0, np.float64(spec.w0), lim))
    if r0 > 1.0 + 1e-9:
        raise TrajectoryLimitError(f"start state exceeds the vehicle limits (ratio {r0:.3f})")
    thresh = None
    T = _initial_times(spec, lim)
    best, since_best = math.inf, 0
    feasible: tuple[FloatArray, FloatArray] | None = None
    tight = 0
    local, local_best = True, (math.inf, T)
    prev: tuple[FloatArray, FloatArray] | None = None
    for it in range(_MAX_ALLOC_ITERS):
        C = _solve(spec, T)
        r = _segment_ratios(C, T, lim)
        if thresh is None:
            thresh = np.full(T.shape, target)
            # a fixed start (end) state near a limit: allow a little above it, never above
            # _HARD_RATIO of the limit (the sampling margin), so stretching can converge
            thresh[0] = max(target, min(r0 + 0.02, _HARD_RATIO), r0 * (1 + 1e-6))
            if spec.v1 is not None:
                r1 = float(_state_ratio(spec.v1, spec.a1 if spec.a1 is not None else np.zeros(3),
                                        np.float64(spec.w1 or 0.0), lim))
                thresh[-1] = max(thresh[-1], min(r1 + 0.02, _HARD_RATIO), r1 * (1 + 1e-6))
        bad = r > thresh
        if not bad.any():
            # feasible; tighten clearly slow segments (at most twice), keeping this if that fails
            feasible = (C, T)
            slow = r < 0.85 * target
            if tight < 2 and slow.any():
                tight += 1
                k = np.where(slow, np.maximum(r / target * 1.02, 0.6), 1.0)
                T = _smooth_times(np.maximum(T * k, lim.min_segment_s))
                continue
            return C, T
        if feasible is not None:
            return feasible
        worst = float(np.max(r / thresh))
        if local and it < _LOCAL_ITERS and worst < local_best[0]:
            # local: stretch the offending segments, their neighbours a little (a lone long
            # segment between short ones makes the spline overshoot), while that helps
            local_best = (worst, T.copy())
            f = np.where(bad, np.minimum(np.maximum(r / thresh, 1.0) * 1.03, 2.5), 1.0)
            if prev is not None:
                # secant on log r vs log T where the last stretch helped (a moving start state
                # makes r fall slower than 1/T)
                with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                    slope = np.log(r / prev[1]) / np.log(T / prev[0])
                    sec = (thresh / r) ** (1.0 / slope) * 1.01
                use = bad & np.isfinite(slope) & (slope < -0.05) & np.isfinite(sec)
                f[use] = np.clip(sec[use], 1.0, 2.5)
            prev = (T.copy(), r.copy())
            g = np.sqrt(f)
            f[:-1] = np.maximum(f[:-1], g[1:])
            f[1:] = np.maximum(f[1:], g[:-1])
            T = _smooth_times(T * f)
            continue
        if local:
            local = False
            if worst >= local_best[0]:  # the last local step made it worse: undo it
                worst, T = local_best[0], local_best[1].copy()
        # global: scale every segment (exact for rest-to-rest: v ~ 1/k, a ~ 1/k^2)
        if worst < best * 0.99:
            best, since_best = worst, 0
        else:
            since_best += 1
        if since_best >= 3 or float(np.sum(T)) > _MAX_TOTAL_S:
            break  # stretching no longer helps (e.g. a start state that must be undone)
        T = T * min(worst * 1.02, 2.5)
    C = _solve(spec, T)
    tr = PiecewiseQuintic(np.concatenate([[0.0], np.cumsum(T)[:-1]]), T, C)
    problems = tr.check_limits(lim)
    if problems:
        raise TrajectoryLimitError("time allocation cannot meet the limits: " + "; ".join(problems))
    return C, T


def yaw_profile(t_knots_s: ArrayLike, yaw_rad: ArrayLike, yaw_rate0: float = 0.0,
                yaw_acc0: float = 0.0, yaw_rate_end: float | None = 0.0,
                yaw_acc_end: float | None = 0.0, *, steady_at_knots: bool = False) -> FloatArray:
    """Minimum-jerk unwrapped heading through yaw_rad (n,) at fixed knot times t_knots_s (n,)
    (NaN = free): (n-1, 6) coefficients per segment. Times are not stretched; check the rate
    with ``with_yaw(...).max_yaw_rate_dps()``.

    steady_at_knots=True makes every segment a rest-to-rest turn (yaw rate and yaw acceleration
    0 at every knot; NaN knots take the previous heading): no ringing between held headings, the
    camera is still at each capture, and the peak rate of a segment is exactly
    1.875 |dyaw| / T. The boundary-rate arguments are then ignored.
    """
    tk = np.asarray(t_knots_s, dtype=float).reshape(-1)
    y = np.asarray(yaw_rad, dtype=float).reshape(-1)
    if steady_at_knots:
        if tk.shape != y.shape or tk.size < 2 or np.any(np.diff(tk) <= 0):
            raise ValueError("yaw_profile: need (n >= 2,) strictly increasing times and yaws")
        y = y.copy()
        if not np.isfinite(y[0]):
            y[0] = 0.0
        for i in range(1, y.size):
            if not np.isfinite(y[i]):
                y[i] = y[i - 1]
        y = unwrap_yaw(y)
        T = np.diff(tk)
        z = np.zeros((T.size, 6))
        z[:, 0], z[:, 3] = y[:-1], y[1:]
        return np.asarray(np.einsum("mij,mj->mi", hermite_matrix(T), z))
    pts = np.zeros((tk.size, 3))
    pts[:, 0] = np.arange(tk.size)
    tr = min_jerk_through(pts, tk, None, None, None, None, yaw_rad=y, yaw_rate0=yaw_rate0,
                          yaw_acc0=yaw_acc0, yaw_rate_end=yaw_rate_end, yaw_acc_end=yaw_acc_end)
    return tr.coeffs[:, 3, :].copy()


def with_yaw(traj: PiecewiseQuintic, yaw_coeffs: ArrayLike) -> PiecewiseQuintic:
    """The same xyz with a new yaw row (m, 6)."""
    c = np.array(traj.coeffs)
    c[:, 3, :] = np.asarray(yaw_coeffs, dtype=float)
    return PiecewiseQuintic(traj.t0_s, traj.T_s, c)
