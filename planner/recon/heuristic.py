"""The reconstructability formulas as pure functions (paper eq. 1-7; see
``planner.recon.reconstructability`` for the
definitions and the incremental state), and ``reference_h``: h of every point recomputed from
scratch, pair by pair, the obviously correct reference the incremental ``ReconState`` is tested
against."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike
from scipy.special import expit

from planner.arrays import FloatArray, FloatingArray, IntArray
from planner.params import ReconParams
from planner.recon.camera import _position


# ----------------------------------------------------------------------------- pure functions
def w_terms(
    cos_alpha: ArrayLike,
    d_m: ArrayLike,
    cos_theta_m: ArrayLike,
    params: ReconParams,
    d_max_m: float,
) -> FloatingArray:
    """Eq. 1-4 from the pair's cos(alpha), max distance and cos of the max incidence angle."""
    ca = np.clip(np.asarray(cos_alpha), -1.0, 1.0)
    alpha = np.arccos(ca)
    w1 = expit(params.k1 * (alpha - params.alpha1_rad))
    w2 = expit(-params.k2 * (alpha - params.alpha2_rad))
    w3 = 1.0 - np.minimum(np.asarray(d_m) / d_max_m, 1.0)
    return np.asarray(w1 * w2 * w3 * np.asarray(cos_theta_m))


def w_pair(
    point: ArrayLike,
    normal: ArrayLike,
    view_i: ArrayLike,
    view_j: ArrayLike,
    params: ReconParams,
    d_max_m: float,
) -> float:
    """w(s, v_i, v_j) (eq. 1) for one point (3,), its unit normal (3,) and two positions (3,)."""
    s = _position(point, "point")
    n = _position(normal, "normal")
    vi = _position(view_i, "view_i") - s
    vj = _position(view_j, "view_j") - s
    di, dj = float(np.linalg.norm(vi)), float(np.linalg.norm(vj))
    ui, uj = vi / di, vj / dj
    cos_t = min(float(n @ ui), float(n @ uj))
    return float(w_terms(float(ui @ uj), max(di, dj), cos_t, params, d_max_m))


def h_prime_of(h: ArrayLike, params: ReconParams) -> FloatArray:
    """Eq. 6: h' = 2 h_max (0.5 - 1/(1 + exp(k3 h))) = h_max tanh(k3 h / 2). Any shape."""
    return np.asarray(params.h_max * np.tanh(0.5 * params.k3 * np.asarray(h, dtype=np.float64)))


def point_contributions(h0: ArrayLike, h: ArrayLike, params: ReconParams) -> FloatArray:
    """Eq. 7 terms ``h0 / h * h'(h)`` with 0/0 (point seen by one view only) taken as 0."""
    h0a = np.asarray(h0, dtype=np.float64)
    ha = np.asarray(h, dtype=np.float64)
    ok = ha > 0
    return np.where(ok, h0a / np.where(ok, ha, 1.0), 0.0) * h_prime_of(ha, params)


# ----------------------------------------------------------------------------- reference
def reference_h(
    views: list[tuple[FloatArray, float, float]],
    points: ArrayLike,
    normals: ArrayLike,
    visible_sets: list[IntArray],
    params: ReconParams,
    d_max_m: float,
) -> FloatArray:
    """h of every point from scratch, pair by pair (eq. 5), with the max_obs storage rule.

    views: committed (pos, yaw, pitch) in commit order; visible_sets[i]: indices view i sees.
    Pair (i, j), i < j, counts when both see the point and i was among the point's first
    ``max_obs_per_point`` observers.
    """
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    h = np.zeros(len(pts))
    observers: list[list[int]] = [[] for _ in range(len(pts))]
    for vi, vis in enumerate(visible_sets):
        for k in vis:
            observers[int(k)].append(vi)
    for k, obs in enumerate(observers):
        for a in range(len(obs)):
            for b in range(a + 1, len(obs)):
                if a >= params.max_obs_per_point:
                    continue
                h[k] += w_pair(pts[k], nrm[k], views[obs[a]][0], views[obs[b]][0], params,
                               d_max_m)
    return h
