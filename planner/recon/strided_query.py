"""The search's marginal gain per direction estimated on a subsample of the surface points
(``SearchParams.gain_stride``; issue 13 part 2, planning time).

``ReconState.query(pos, cap_h)`` sums, over every point a view at pos sees, the rise of
min(h', cap_h) the view would give (plus k7 per point no view has seen yet), per direction of the
camera's set; the rise needs the point's pair terms (eq. 1-4) against every observation stored
at it, which is most of a query's work. ``strided_gain_query`` computes the rise only at the
points whose index is a multiple of ``stride`` and counts each of them ``stride`` times (the
planner's samples are laid out surface by surface, so every stride-th index is a spread-out
subsample); the k7 term of the new points is counted at every point (it needs no pair terms).
It is an estimate of the search's score, not of what is committed: the commits, the stop test
(coverage), the photos' own gain (planner.recon.capture_gain) and the pruning use every point.
With stride 1 it is ``query(pos, cap_h)`` (up to float32 rounding of the sum; tested), and for
any stride it is the direct sum over the subsample (``reference_strided_gain``, tested).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.recon.heuristic import h_prime_of
from planner.recon.pair_weights import view_geometry
from planner.recon.reconstructability import ReconState


def strided_gain_query(state: ReconState, pos: ArrayLike, cap_h: float, stride: int
                       ) -> tuple[FloatArray, int]:
    """(gain (k,) per direction of ``camera.directions()``, index of the best) of a view at
    pos (3,) metres ENU, the rise of min(h', cap_h) estimated on every stride-th point (module
    docstring). Nothing is committed."""
    vs = state.visibility.view_set(pos)
    if vs.size == 0:
        return np.zeros(state.camera.n_directions), 0
    p = state.params
    idx = vs.indices
    h = state._h[idx]
    hp = h_prime_of(h, p)
    res = state.gain_resolved(vs)
    mask = (hp < cap_h) & (idx % stride == 0)
    if res is not None:
        mask &= res
    below = np.flatnonzero(mask)
    score = np.zeros(idx.size, dtype=np.float64)
    if below.size:
        bi, u, d, c = view_geometry(vs, below)
        dh = state._dh(bi, u, d, c)
        score[below] = stride * (np.minimum(h_prime_of(h[below] + dh, p), cap_h) - hp[below])
    new = state._seen[idx] == 0
    score += p.k7 * (new if res is None else new & res)
    nz = np.flatnonzero(score)
    fov = state.camera.in_fov_offsets_all(np.take(vs.offsets, nz, axis=0))
    out = (fov.astype(np.float32) @ score[nz].astype(np.float32)).astype(np.float64)
    return out, int(np.argmax(out))


def reference_strided_gain(state: ReconState, pos: ArrayLike, cap_h: float, stride: int
                           ) -> FloatArray:
    """``strided_gain_query``'s gains the obvious way: every point's rise (its pair terms
    summed), kept at the stride-th points times stride, plus k7 per new point, per direction."""
    vs = state.visibility.view_set(pos)
    if vs.size == 0:
        return np.zeros(state.camera.n_directions)
    idx, u, d, c = view_geometry(vs)
    dh = state._delta_h(idx, u, d, c)[0]
    h = state.h[idx]
    rise = (np.minimum(h_prime_of(h + dh, state.params), cap_h)
            - np.minimum(h_prime_of(h, state.params), cap_h))
    ok = np.ones(idx.size, dtype=bool)
    if state.gain_gsd_limit_m is not None:
        ok = vs.dist_m.astype(np.float64) <= state.gain_gsd_limit_m * vs.cos_incidence
    score = np.where((idx % stride == 0) & ok, stride * rise, 0.0)
    score += state.params.k7 * ((state.n_observations[idx] == 0) & ok)
    fov = state.camera.in_fov_offsets_all(vs.offsets)
    return np.asarray(fov.astype(np.float64) @ score)


__all__ = ["reference_strided_gain", "strided_gain_query"]
