"""The vectorised pair weight w(s, v, v_j) (paper eq. 1-4) of a new view v against the
observations ``planner.recon.reconstructability.ReconState`` stores per sample point, and the
per-point view geometry (u, d, cos theta) it takes; the scalar formula they implement is
``planner.recon.heuristic.w_pair`` (tested equal).

Array contracts: the store is ``obs`` (n, m, 5) float32, per slot the unit vector point ->
view (3), the distance (m) and cos theta (``OBS_U``, ``OBS_D``, ``OBS_COS``), m =
``max_obs_per_point`` slots per point; a new view is given at ``idx`` (p,) point indices with
``u`` (p, 3), ``d`` (p,), ``cos_t`` (p,) float32.
"""

from __future__ import annotations

import numpy as np

from planner.arrays import Float32Array, FloatArray, Int32Array, IntArray
from planner.params import ReconParams
from planner.recon.visibility import VisibleSet

# the packed observation store (``pair_weights``' obs): fields per slot
OBS_FIELDS = 5
OBS_U = slice(0, 3)
OBS_D = 3
OBS_COS = 4


def view_geometry(
    vs: VisibleSet, sel: IntArray | None = None
) -> tuple[IntArray, Float32Array, Float32Array, Float32Array]:
    """(point indices (p,), unit vectors point -> view (p, 3), distances (p,), cos theta (p,))
    of the points a view sees (``sel``: only those rows of ``vs``)."""
    if sel is None:
        idx, off, d, c = vs.indices, vs.offsets, vs.dist_m, vs.cos_incidence
    else:
        idx, off, d, c = vs.indices[sel], vs.offsets[sel], vs.dist_m[sel], vs.cos_incidence[sel]
    u = (-off / np.maximum(d, np.float32(1e-9))[:, None]).astype(np.float32)
    return idx, u, d, c


def pair_weights(
    obs: Float32Array,
    idx: IntArray,
    u: Float32Array,
    d: Float32Array,
    cos_t: Float32Array,
    n_slots: Int32Array,
    params: ReconParams,
    d_max_m: float,
) -> tuple[IntArray, IntArray, Float32Array]:
    """w(s, v, v_j) of a view (per-point u, d, cos theta) against each point's first
    n_slots stored observations, on the valid (point, slot) pairs only.

    obs: (n, m, 5) float32, the store packed per slot as (u_x, u_y, u_z, d, cos theta) (see
    ``OBS_U``, ``OBS_D``, ``OBS_COS``): one gather of 20 bytes per pair instead of three
    (the gathers were half of this function's time; the same values).

    Returns (rows (T,) positions in idx, lin (T,) flat index into the (n, max_obs) arrays,
    w (T,) float32). Flat rather than padded so that a few points with many observations
    do not make every point pay for them; element-wise numpy only (no BLAS, whose threads
    stall on a loaded machine)."""
    total = int(n_slots.sum())
    if total == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, np.zeros(0, dtype=np.float32)
    max_obs = obs.shape[1]
    # np.take rather than fancy indexing: several times faster for row gathers
    starts = np.cumsum(n_slots) - n_slots
    rows = np.repeat(np.arange(idx.size), n_slots)
    lin = np.repeat(idx * max_obs - starts, n_slots) + np.arange(total)
    p = params
    o = np.take(obs.reshape(-1, OBS_FIELDS), lin, axis=0)
    ur = np.take(u, rows, axis=0)
    cos_a = o[:, 0] * ur[:, 0]
    cos_a += o[:, 1] * ur[:, 1]
    cos_a += o[:, 2] * ur[:, 2]
    np.clip(cos_a, -1.0, 1.0, out=cos_a)
    alpha = np.arccos(cos_a)
    # sigmoid(x) = (1 + tanh(x / 2)) / 2, in float32 (scipy's expit is 7x slower here)
    w = np.tanh(np.float32(0.5 * p.k1) * (alpha - np.float32(p.alpha1_rad)))
    w += 1.0
    w2 = np.tanh(np.float32(-0.5 * p.k2) * (alpha - np.float32(p.alpha2_rad)))
    w2 += 1.0
    w *= w2
    w *= np.float32(0.25)
    dm = np.maximum(o[:, OBS_D], np.take(d, rows))
    w *= np.float32(1.0) - np.minimum(dm * np.float32(1.0 / d_max_m), np.float32(1.0))
    w *= np.minimum(o[:, OBS_COS], np.take(cos_t, rows))
    return rows, lin, w


def reference_pair_weights(
    obs_u: Float32Array,
    obs_d: Float32Array,
    obs_cos: Float32Array,
    idx: IntArray,
    u: Float32Array,
    d: Float32Array,
    cos_t: Float32Array,
    n_slots: Int32Array,
    params: ReconParams,
    d_max_m: float,
) -> FloatArray:
    """``pair_weights``' w the plain way, from the store as three arrays (obs_u (n, m, 3),
    obs_d and obs_cos (n, m)): a loop over the points and their first n_slots slots, in the
    same float32 operations. -> (T,) float32, in ``pair_weights``' order."""
    p = params
    out: list[np.float32] = []
    for r, i in enumerate(idx):
        for j in range(int(n_slots[r])):
            ou = obs_u[i, j]
            ca = ou[0] * u[r, 0]
            ca += ou[1] * u[r, 1]
            ca += ou[2] * u[r, 2]
            a = np.arccos(np.clip(ca, np.float32(-1.0), np.float32(1.0)))
            w = (np.tanh(np.float32(0.5 * p.k1) * (a - np.float32(p.alpha1_rad)))
                 + np.float32(1.0))
            w = w * (np.tanh(np.float32(-0.5 * p.k2) * (a - np.float32(p.alpha2_rad)))
                     + np.float32(1.0))
            w = w * np.float32(0.25)
            dm = max(obs_d[i, j], d[r])
            w = w * (np.float32(1.0) - min(dm * np.float32(1.0 / d_max_m), np.float32(1.0)))
            out.append(w * min(obs_cos[i, j], cos_t[r]))
    return np.asarray(out, dtype=np.float32)
