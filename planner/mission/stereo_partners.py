"""Stereo match partners for the photo passes (issue 15, h-e95; off by default).

With ``SearchParams.prune_stereo_partners`` the pruning's match partners
(planner.mission.prune_captures, swap_captures: photos sharing ``prune_min_overlap`` of their
samples) must also be a pair the reconstruction's dense stage measures precisely: optical axes
within ``prune_stereo_max_axis_deg`` (near-parallel, like the oblique baseline's along-track
pairs at one pitch and heading) and a baseline / depth ratio within
``prune_stereo_base_depth`` (the dense stage's ``min_base_depth_ratio`` .. ``max_base_depth_ratio``,
daemon.reconstruct.params.DenseParams); depth is the median distance from the photo to the
samples it sees. The matching rule then keeps every remaining photo min(``prune_min_partners``,
its stereo partners before) such partners. Why: on town 12+17 the dense points' Error 95 tail
is not in the pairs' predicted precision (distance, triangulation angle), and our photos have
far fewer like-oriented neighbours than TSP's. Measured there (docs/benchmarks.md, "Town 12+17:
Error 95", h-e95) with ``recon.count_max_incidence_deg=60``: like-oriented neighbours 29 -> 39 %
of the photos, but Error 95 35.3 -> 36.2 cm, 204 photos against 190, C @ 30 cm 96.68 -> 95.76 %;
not in any preset.

Array contracts: ``view`` (N,) int photo index and ``dist_m`` (N,) metres of every observation;
captures as planner.io.planfile.Capture; partner matrices (n, n) bool csr, symmetric.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import sparse

from planner.arrays import FloatArray, IntArray
from planner.io.planfile import Capture
from planner.params import SearchParams
from planner.recon.camera import camera_basis


def median_depth_m(view: IntArray, dist_m: FloatArray, n_views: int) -> FloatArray:
    """(n_views,) median distance of each photo's observations, metres (NaN: none)."""
    out = np.full(n_views, np.nan)
    if view.size == 0:
        return out
    order = np.lexsort((dist_m, view))
    v, d = view[order], dist_m[order]
    starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
    ends = np.r_[starts[1:], v.size]
    for s, e in zip(starts, ends, strict=True):
        out[v[s]] = float(np.median(d[s:e]))
    return out


def stereo_compatible(captures: list[Capture], depth_m: FloatArray, rows: IntArray,
                      cols: IntArray, search: SearchParams) -> np.ndarray:
    """(m,) bool: photos rows[i], cols[i] make a stereo pair (module docstring)."""
    yaw = np.array([c.yaw_rad for c in captures], dtype=np.float64)
    pitch = np.array([c.gimbal_pitch_rad for c in captures], dtype=np.float64)
    pos = np.array([c.pos_enu for c in captures], dtype=np.float64).reshape(-1, 3)
    fwd = camera_basis(yaw, pitch)[0]
    cos_axis = np.einsum("ij,ij->i", fwd[rows], fwd[cols])
    ok_axis = cos_axis >= math.cos(math.radians(search.prune_stereo_max_axis_deg))
    base = np.linalg.norm(pos[rows] - pos[cols], axis=1)
    lo, hi = search.prune_stereo_base_depth
    with np.errstate(invalid="ignore", divide="ignore"):
        ratio = base / depth_m[rows]
    ok_ratio = np.isfinite(ratio) & (ratio >= lo) & (ratio <= hi)
    return np.asarray(ok_axis & ok_ratio, dtype=bool)


def restrict_to_stereo(part: sparse.csr_matrix, captures: list[Capture], view: IntArray,
                       dist_m: FloatArray, search: SearchParams) -> sparse.csr_matrix:
    """``part`` (match partners) cut to the stereo-compatible ones when
    ``search.prune_stereo_partners`` (the same matrix otherwise). Symmetric: a pair is kept
    when either photo's depth admits its baseline."""
    if not search.prune_stereo_partners:
        return part
    n = part.shape[0]
    coo = part.tocoo()
    depth = median_depth_m(np.asarray(view, dtype=np.int64),
                           np.asarray(dist_m, dtype=np.float64), n)
    r, c = coo.row.astype(np.int64), coo.col.astype(np.int64)
    ok = stereo_compatible(captures, depth, r, c, search) | \
        stereo_compatible(captures, depth, c, r, search)
    return sparse.csr_matrix((np.ones(int(ok.sum()), dtype=bool), (r[ok], c[ok])),
                             shape=(n, n))
