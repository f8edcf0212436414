"""The piecewise quintic trajectory type (``PiecewiseQuintic``) and its evaluation, maxima,
energy and (de)serialisation; see ``planner.traj.trajectory`` (the interface) for the method.
The builders (``min_jerk_through``, ``extend``, yaw profiles): ``planner.traj.build``."""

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
from planner.traj.polynomials import (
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


def _as_points(p: ArrayLike, name: str) -> FloatArray:
    a = np.asarray(p, dtype=np.float64)
    if a.ndim == 1 and a.size == 3:
        a = a[None, :]
    if a.ndim != 2 or a.shape[1] != 3 or not np.all(np.isfinite(a)):
        raise ValueError(f"{name}: expected finite (n, 3) array, got shape {a.shape}")
    return a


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

    def positions(self, t_s: ArrayLike) -> FloatArray:
        """t_s (n,) seconds -> (n, 3) metres ENU (``position`` on a flat array of times)."""
        return self._eval(np.asarray(t_s, dtype=np.float64).reshape(-1), 0, slice(0, 3))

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

    def _limit_maxima(self) -> tuple[float, float, float, float, float]:
        """(max horizontal speed m/s, climb m/s, descent m/s, acceleration m/s^2, yaw rate
        deg/s): the values of ``max_horizontal_speed_mps``, ``max_vertical_speeds``,
        ``max_accel_mps2`` and ``max_yaw_rate_dps``, to the last bit, from two
        ``poly_max_unit`` calls instead of six (its rows are independent: stacking them changes
        no row's arithmetic)."""
        m = self.n_segments
        sq_h = poly_sq_sum(self._unit(1, slice(0, 2)))  # (m, 11)
        sq_a = poly_sq_sum(self._unit(2, slice(0, 3)))
        vz = self._unit(1, slice(2, 3))[:, 0, :]  # (m, 6)
        w = self._unit(1, slice(3, 4))[:, 0, :]
        top2 = poly_max_unit(np.concatenate([sq_h, sq_a]))[0]
        top1 = poly_max_unit(np.concatenate([vz, -vz, w, -w]))[0]
        h, a = (math.sqrt(max(float(np.max(top2[k * m:(k + 1) * m])), 0.0)) for k in range(2))
        climb, descent, w_hi, w_lo = (float(np.max(top1[k * m:(k + 1) * m])) for k in range(4))
        return (h, max(climb, 0.0), max(descent, 0.0), a,
                math.degrees(max(w_hi, w_lo, 0.0)))

    def check_limits(self, limits: VehicleLimits, rtol: float = 1e-6) -> list[str]:
        """Exact check; returns the violated limits as readable strings (empty when valid)."""
        out = []
        h, climb, descent, acc, yaw = self._limit_maxima()
        for name, val, lim in (
            ("horizontal speed", h, limits.v_xy_mps),
            ("climb", climb, limits.v_up_mps), ("descent", descent, limits.v_down_mps),
            ("acceleration", acc, limits.a_max_mps2),
            ("yaw rate", yaw, limits.yaw_rate_dps),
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
