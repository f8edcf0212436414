"""The vectorised pair weight w(s, v, v_j) (paper eq. 1-4) of a new view v against the
observations ``planner.recon.reconstructability.ReconState`` stores per sample point, and the
per-point view geometry (u, d, cos theta) it takes; the scalar formula they implement is
``planner.recon.heuristic.w_pair`` (tested equal).

Array contracts: the store is ``obs_u`` (n, m, 3) float32 unit vectors point -> view,
``obs_d`` (n, m) float32 distances (m), ``obs_cos`` (n, m) float32 cos theta, m =
``max_obs_per_point`` slots per point; a new view is given at ``idx`` (p,) point indices with
``u`` (p, 3), ``d`` (p,), ``cos_t`` (p,) float32.
"""

from __future__ import annotations

import numpy as np

from planner.arrays import Float32Array, FloatArray, Int32Array, IntArray
from planner.params import ReconParams
from planner.recon.visibility import VisibleSet


def view_geometry(
    vs: VisibleSet, sel: IntArray | None = None
) -> tuple[IntArray, Float32Array, Float32Array, Float32Array]:
    """(point indices (p,), unit vectors point -> view (p, 3), distances (p,), cos theta (p,))
    of the points a view sees (``sel``: only those rows of ``vs``)."""
    if sel is None:
        idx, off, d, c = vs.indices, vs.offsets, vs.dist_m, vs.cos_incidence
    else:
        idx, off, d, c = vs.indices[sel], vs.offsets[sel], vs.dist_m[sel], vs.cos_incidence[sel]
    from planner.recon.compiled_geometry import unit_to_view  # numba: on first use

    return idx, unit_to_view(off, d), d, c  # -off / max(d, 1e-9), float32


def pair_weights(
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
) -> tuple[IntArray, IntArray, Float32Array]:
    """w(s, v, v_j) of a view (per-point u, d, cos theta) against each point's first
    n_slots stored observations, on the valid (point, slot) pairs only.

    Returns (rows (T,) positions in idx, lin (T,) flat index into the (n, max_obs) arrays,
    w (T,) float32). Flat rather than padded so that a few points with many observations
    do not make every point pay for them. The gathers and products are compiled
    (planner.recon.compiled_pairs: the same bits as ``reference_pair_weights``), numpy's
    float32 arccos and tanh stay; a store that is not a writeable C-contiguous float32 array
    (a read-only view, planner.recon.stored_obs) takes the numpy form."""
    total = int(n_slots.sum())
    if total == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, np.zeros(0, dtype=np.float32)
    if not all(a.dtype == np.float32 and a.flags.c_contiguous and a.flags.writeable
               for a in (obs_u, obs_d, obs_cos)):
        return reference_pair_weights(obs_u, obs_d, obs_cos, idx, u, d, cos_t, n_slots,
                                      params, d_max_m)
    from planner.recon.compiled_pairs import pair_inputs, pair_products

    rows, lin, cos_a, w3, cmin = pair_inputs(obs_u, obs_d, obs_cos, idx, u, d, cos_t,
                                             n_slots, total, d_max_m)
    t1, t2 = _angle_tanh(cos_a, params)
    return rows, lin, pair_products(t1, t2, w3, cmin)


def _angle_tanh(cos_a: Float32Array, p: ReconParams) -> tuple[Float32Array, Float32Array]:
    """The two parallax terms' tanh of every pair (eq. 1-2's sigmoids as
    sigmoid(x) = (1 + tanh(x / 2)) / 2, in float32: scipy's expit is 7x slower here)."""
    alpha = np.arccos(cos_a)
    t1 = np.tanh(np.float32(0.5 * p.k1) * (alpha - np.float32(p.alpha1_rad)))
    t2 = np.tanh(np.float32(-0.5 * p.k2) * (alpha - np.float32(p.alpha2_rad)))
    return t1, t2


def pair_delta_h(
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
    """(p,) float64 per point the sum of its pair weights (``pair_weights``' w summed over
    the point's n_slots slots; 0 without slots): the h increase a view would give (the
    searches' gains need only this). The same bits as ``reference_pair_delta_h``: the weights
    as ``pair_weights`` forms them, without its rows and flat indices, and the sums in
    ``np.add.reduceat``'s order (planner.recon.compiled_pairs.slot_sums)."""
    total = int(n_slots.sum())
    if total == 0:
        return np.zeros(idx.size, dtype=np.float64)
    if not all(a.dtype == np.float32 and a.flags.c_contiguous and a.flags.writeable
               for a in (obs_u, obs_d, obs_cos)):
        return reference_pair_delta_h(obs_u, obs_d, obs_cos, idx, u, d, cos_t, n_slots,
                                      params, d_max_m)
    from planner.recon.compiled_pairs import pair_products, slot_inputs, slot_sums

    cos_a, w3, cmin = slot_inputs(obs_u, obs_d, obs_cos, idx, u, d, cos_t, n_slots, total,
                                  d_max_m)
    t1, t2 = _angle_tanh(cos_a, params)
    return slot_sums(pair_products(t1, t2, w3, cmin), n_slots)


def reference_pair_delta_h(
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
    """``pair_delta_h`` in numpy: ``pair_weights`` summed per point by ``np.add.reduceat``
    (the form ``ReconState._delta_h`` keeps)."""
    _, _, w = pair_weights(obs_u, obs_d, obs_cos, idx, u, d, cos_t, n_slots, params, d_max_m)
    dh = np.zeros(idx.size, dtype=np.float64)
    nz = n_slots > 0
    if w.size:
        starts = (np.cumsum(n_slots) - n_slots)[nz]
        dh[nz] = np.add.reduceat(w.astype(np.float64), starts)
    return dh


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
) -> tuple[IntArray, IntArray, Float32Array]:
    """``pair_weights`` in numpy alone: the reference twin of the compiled form (the same
    bits, tests/test_compiled_pairs.py), and the form taken for a read-only store.

    Returns (rows (T,) positions in idx, lin (T,) flat index into the (n, max_obs) arrays,
    w (T,) float32). Flat rather than padded so that a few points with many observations
    do not make every point pay for them; element-wise numpy only (no BLAS, whose threads
    stall on a loaded machine)."""
    total = int(n_slots.sum())
    if total == 0:
        z = np.zeros(0, dtype=np.int64)
        return z, z, np.zeros(0, dtype=np.float32)
    max_obs = obs_d.shape[1]
    # np.take rather than fancy indexing: several times faster for row gathers
    starts = np.cumsum(n_slots) - n_slots
    rows = np.repeat(np.arange(idx.size), n_slots)
    lin = np.repeat(idx * max_obs - starts, n_slots) + np.arange(total)
    p = params
    ou = np.take(obs_u.reshape(-1, 3), lin, axis=0)
    ur = np.take(u, rows, axis=0)
    cos_a = ou[:, 0] * ur[:, 0]
    cos_a += ou[:, 1] * ur[:, 1]
    cos_a += ou[:, 2] * ur[:, 2]
    np.clip(cos_a, -1.0, 1.0, out=cos_a)
    alpha = np.arccos(cos_a)
    # sigmoid(x) = (1 + tanh(x / 2)) / 2, in float32 (scipy's expit is 7x slower here)
    w = np.tanh(np.float32(0.5 * p.k1) * (alpha - np.float32(p.alpha1_rad)))
    w += 1.0
    w2 = np.tanh(np.float32(-0.5 * p.k2) * (alpha - np.float32(p.alpha2_rad)))
    w2 += 1.0
    w *= w2
    w *= np.float32(0.25)
    dm = np.maximum(np.take(obs_d.reshape(-1), lin), np.take(d, rows))
    w *= np.float32(1.0) - np.minimum(dm * np.float32(1.0 / d_max_m), np.float32(1.0))
    w *= np.minimum(np.take(obs_cos.reshape(-1), lin), np.take(cos_t, rows))
    return rows, lin, w
