"""Builders of piecewise quintic trajectories: the minimum-jerk spline through waypoints with
limit-respecting time allocation, and the yaw profile (see planner.traj.trajectory for the
method)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import ArrayLike

from planner.arrays import BoolArray, FloatArray
from planner.frames import wrap_angle_rad
from planner.params import VehicleLimits
from planner.traj.polynomials import deriv_coeffs, hermite_matrix, knot_energy_matrix
from planner.traj.quintic import N_COEFF, PiecewiseQuintic, TrajectoryLimitError, _as_points

_SAMPLES_PER_SEGMENT = 16
_MAX_ALLOC_ITERS = 40
_LOCAL_ITERS = 6
_NEIGHBOUR_RATIO = 3.0
_HARD_RATIO = 0.99
_MAX_TOTAL_S = 3600.0  # a single built trajectory never needs longer than an hour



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


def _solve_knots(vals: FloatArray, fixed: BoolArray, H: FloatArray) -> FloatArray:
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


def extend(traj: PiecewiseQuintic, waypoints_enu: ArrayLike, *, yaw_rad: ArrayLike | None = None,
           v_end: ArrayLike | None = None, a_end: ArrayLike | None = (0.0, 0.0, 0.0),
           yaw_rate_end: float | None = 0.0, yaw_acc_end: float | None = 0.0,
           limits: VehicleLimits | None = None, resolve_last: int = 0) -> PiecewiseQuintic:
    """``traj`` followed by new segments through waypoints_enu (k, 3), C2 at the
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
    r = int(np.clip(resolve_last, 0, traj.n_segments - 1))
    base = traj.truncate_segments(traj.n_segments - r)
    if r:
        knots = traj.knot_times_s()[-r:]
        wp = np.vstack([traj.position(knots), wp])
        ya = np.concatenate([traj.yaw(knots), ya])
    st = base.end_state()
    new = min_jerk_through(
        np.vstack([st.pos_enu, wp]), None, st.vel_enu, st.acc_enu, v_end, a_end, limits,
        yaw_rad=np.concatenate([[st.yaw_rad], ya]), yaw_rate0=st.yaw_rate_rps,
        yaw_acc0=st.yaw_acc_rps2, yaw_rate_end=yaw_rate_end, yaw_acc_end=yaw_acc_end,
        t_start_s=base.duration_s)
    return PiecewiseQuintic._trusted(np.concatenate([base.t0_s, new.t0_s]),
                                     np.concatenate([base.T_s, new.T_s]),
                                     np.concatenate([base.coeffs, new.coeffs]))
