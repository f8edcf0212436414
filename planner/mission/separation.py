"""Inter-vehicle separation (paper eq. 12) and clearance from the mesh, with references.

Separation, exact: over the common time the time axis is cut at every knot of both trajectories;
on each piece both positions are single quintics, so the squared distance is one polynomial of
degree 10. Its minimum on the piece is at an end or at a real root of its derivative (degree 9),
found as companion-matrix eigenvalues, batched over all pieces (``poly_max_unit``); roots with a
small imaginary part are kept too, so tangencies (double roots) are never lost. Pieces whose
Bernstein-coefficient lower bound (convex-hull property) is above a value the squared distance
takes somewhere are skipped: they cannot hold the minimum. Nothing is sampled, so nothing can
hide between samples.

After the end: a trajectory that ends earlier holds its end point at rest (hovering there; the
plan ends each vehicle at rest above its launch point), so by default (``after_end="hold"``) the
separation is taken over [0, max(duration_a, duration_b)] with the shorter one held;
``after_end="ignore"`` uses only [0, min(...)] (the time both are flying their plans).

Clearance, provably dense: ``clearance_fn`` (n, 3) -> (n,) is a distance to the mesh, hence
1-Lipschitz in space, and the position moves at most v_max (the exact maximum speed) per second,
so between samples t_i and t_{i+1} = t_i + h the clearance is at least
(c_i + c_{i+1} - v_max h) / 2 >= min(c) - v_max h / 2. The step is h = resolution_m / v_max
(default 0.2 m of travel, i.e. at most 0.1 m of margin), and the returned figure is that
guaranteed lower bound minus the field's own ``error_bound_m``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Literal, NamedTuple

import numpy as np

from planner.arrays import FloatArray
from planner.traj.polynomials import poly_max_unit, poly_sq_sum, scale_to_unit, shift_coeffs
from planner.traj.trajectory import N_COEFF, PiecewiseQuintic

AfterEnd = Literal["hold", "ignore"]
ClearanceFn = Callable[[FloatArray], FloatArray]


_DEG = 2 * (N_COEFF - 1)  # squared distance of quintics: degree 10
_MONO_TO_BERN = np.array([[math.comb(j, i) / math.comb(_DEG, i) if i <= j else 0.0
                           for j in range(_DEG + 1)] for i in range(_DEG + 1)])
_S_POW = np.linspace(0.0, 1.0, 9)[None, :] ** np.arange(_DEG + 1)[:, None]  # (11, 9)


class MinResult(NamedTuple):
    """A minimum distance (metres) and the mission time (s) where it occurs."""

    d_min_m: float
    t_s: float


def _window(a: PiecewiseQuintic, b: PiecewiseQuintic, t_start_s: float | None,
            t_end_s: float | None, after_end: AfterEnd) -> tuple[float, float]:
    if after_end not in ("hold", "ignore"):
        raise ValueError(f"after_end must be 'hold' or 'ignore', got {after_end!r}")
    lo = max(a.start_s, b.start_s) if after_end == "ignore" else min(a.start_s, b.start_s)
    hi = (max(a.duration_s, b.duration_s) if after_end == "hold"
          else min(a.duration_s, b.duration_s))
    if t_start_s is not None:
        lo = max(lo, t_start_s)
    if t_end_s is not None:
        hi = min(hi, t_end_s)
    return lo, hi


def piece_coeffs(traj: PiecewiseQuintic, breaks: FloatArray) -> FloatArray:
    """Position polynomials (K, 3, 6) of traj on pieces [breaks[k], breaks[k+1]] in u = t -
    breaks[k]; pieces must not straddle a knot. Outside its span the trajectory is held."""
    lo, hi = breaks[:-1], breaks[1:]
    mid = 0.5 * (lo + hi)
    idx = np.clip(np.searchsorted(traj.t0_s, mid, side="right") - 1, 0, traj.n_segments - 1)
    c = traj.coeffs[idx, :3, :]
    out = shift_coeffs(c, lo - traj.t0_s[idx])
    for mask, t in ((mid > traj.duration_s, traj.duration_s), (mid < traj.start_s, traj.start_s)):
        if mask.any():
            out[mask] = 0.0
            out[mask, :, 0] = traj.position(t)
    return out


def min_separation(a: PiecewiseQuintic, b: PiecewiseQuintic, *, t_start_s: float | None = None,
                   t_end_s: float | None = None, after_end: AfterEnd = "hold") -> MinResult:
    """Exact minimum of |a(t) - b(t)| over the common time (optionally a window of it)."""
    lo, hi = _window(a, b, t_start_s, t_end_s, after_end)
    if hi < lo:
        return MinResult(math.inf, math.nan)
    if hi - lo <= 1e-12:
        return MinResult(float(np.linalg.norm(a.position(lo) - b.position(lo))), lo)
    kn = np.concatenate([a.knot_times_s(), b.knot_times_s()])
    kn = kn[(kn > lo) & (kn < hi)]
    br = np.unique(np.concatenate([[lo, hi], kn]))
    keep = np.concatenate([[True], np.diff(br) > 1e-9])
    br = br[keep]
    if br[-1] < hi:
        br[-1] = hi
    L = np.diff(br)
    d = scale_to_unit(piece_coeffs(a, br) - piece_coeffs(b, br), L)
    sq = poly_sq_sum(d)  # (K, 11) squared distance per piece, in s in [0, 1]
    # prune: a piece whose Bernstein lower bound exceeds a sampled value anywhere cannot hold
    # the minimum (convex-hull property), so only the others need their roots
    upper = float(np.min(sq @ _S_POW))
    lower = np.min(sq @ _MONO_TO_BERN, axis=1)
    cand = np.nonzero(lower <= upper + 1e-12 * max(1.0, abs(upper)))[0]
    neg_min, s = poly_max_unit(-sq[cand])
    j = int(np.argmax(neg_min))
    k = int(cand[j])
    return MinResult(math.sqrt(max(-float(neg_min[j]), 0.0)), float(br[k] + s[j] * L[k]))


def reference_min_separation(a: PiecewiseQuintic, b: PiecewiseQuintic, dt_s: float = 0.01, *,
                             after_end: AfterEnd = "hold") -> MinResult:
    """Plain dense sampling every dt_s (the obviously correct reference)."""
    lo, hi = _window(a, b, None, None, after_end)
    t = np.append(np.arange(lo, hi, dt_s), hi)
    d = np.linalg.norm(a.position(t) - b.position(t), axis=-1)
    k = int(np.argmin(d))
    return MinResult(float(d[k]), float(t[k]))


def min_separation_fleet(trajs: Sequence[PiecewiseQuintic], after_end: AfterEnd = "hold"
                         ) -> tuple[float, float, int, int]:
    """Smallest pairwise separation: (d_min_m, t_s, i, j); inf when fewer than two vehicles."""
    best = (math.inf, math.nan, -1, -1)
    for i in range(len(trajs)):
        for j in range(i + 1, len(trajs)):
            r = min_separation(trajs[i], trajs[j], after_end=after_end)
            if r.d_min_m < best[0]:
                best = (r.d_min_m, r.t_s, i, j)
    return best


def _apply(clearance_fn: ClearanceFn, pos: FloatArray) -> FloatArray:
    c = np.asarray(clearance_fn(pos), dtype=np.float64).reshape(-1)
    if c.shape != (pos.shape[0],):
        raise ValueError(f"clearance_fn returned shape {c.shape}, expected ({pos.shape[0]},)")
    return c


def min_clearance(traj: PiecewiseQuintic, clearance_fn: ClearanceFn, error_bound_m: float = 0.0,
                  *, resolution_m: float = 0.2, t_start_s: float | None = None,
                  t_end_s: float | None = None) -> MinResult:
    """Guaranteed lower bound of the clearance along traj (see module doc), and the time of the
    smallest sample. clearance_fn: (n, 3) metres ENU -> (n,) metres, 1-Lipschitz."""
    lo = traj.start_s if t_start_s is None else max(traj.start_s, t_start_s)
    hi = traj.duration_s if t_end_s is None else min(traj.duration_s, t_end_s)
    if hi < lo:
        return MinResult(math.inf, math.nan)
    vmax = traj.max_speed_mps()
    span = hi - lo
    n = 2 if vmax * span <= resolution_m else math.ceil(vmax * span / resolution_m) + 1
    t = np.linspace(lo, hi, n)
    c = _apply(clearance_fn, traj.position(t))
    h = span / (n - 1) if n > 1 else 0.0
    lb = float(np.min((c[:-1] + c[1:] - vmax * h) / 2)) if n > 1 else float(c[0])
    k = int(np.argmin(c))
    return MinResult(min(lb, float(c[k])) - error_bound_m, float(t[k]))


def reference_min_clearance(traj: PiecewiseQuintic, clearance_fn: ClearanceFn,
                            dt_s: float = 0.01) -> MinResult:
    """Plain sampling every dt_s, no margin (the reference)."""
    t = np.append(np.arange(traj.start_s, traj.duration_s, dt_s), traj.duration_s)
    c = _apply(clearance_fn, traj.position(t))
    k = int(np.argmin(c))
    return MinResult(float(c[k]), float(t[k]))


__all__ = ["MinResult", "min_clearance", "min_separation", "min_separation_fleet",
           "piece_coeffs", "reference_min_clearance", "reference_min_separation"]
