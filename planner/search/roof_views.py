"""Roof views: neighbours offered at the height where a nadir photo over the roof below sees the
most (``SearchParams.roof_view_fraction``; not in the paper; issue 13 part 2, docs/benchmarks.md
"Photos at matched coverage III").

The search's neighbours lie around v_ext, at the node's own height (``level_tangent``, the
stretched metric), so a vehicle photographs flat roofs from wherever its search happens to fly;
the TSP baseline chooses its views from every candidate for the most gain and over flat roofs
picks higher, wider views (town: its nadir photos see 499 planner samples at a median 34.0 m,
ours 414 at 32.3 m). With this on, every expansion is also offered the ``roof_view_k`` usable
candidates nearest (Euclidean, within r_neib) to the point above v_ext at the column's *roof
view height*: the highest upward-facing sample (normal within ``roof_normal_max_deg`` of up)
within the half short side of a nadir footprint at that distance, plus ``roof_view_fraction`` x
d_max, clipped to the candidates' top level. The score decides, as for any neighbour (the climb
is priced by W1 like any hop). Columns without an upward-facing sample near them get no extra
neighbours, nor does a v_ext already within one lattice spacing of its roof view height.

The heights are computed once per planning run from the planner's samples (never the held-out
ones), per lattice column (the candidates' distinct xy).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.spatial import cKDTree

from planner.arrays import FloatArray, IntArray


class RoofViews:
    """Roof view heights of the candidate columns and the extra neighbours at them.

    cands: (m, 3) candidate viewpoints, metres ENU; points, normals: (n, 3) the planner's samples;
    d_view_m: the view distance above the roof (roof_view_fraction * d_max); tan_half_v: tan of
    half the camera's short (vertical) field of view; spacing_m: the lattice spacing."""

    def __init__(self, cands: FloatArray, points: FloatArray, normals: FloatArray,
                 d_view_m: float, tan_half_v: float, normal_max_deg: float, spacing_m: float,
                 k: int, r_neib_m: float) -> None:
        self.cands = np.asarray(cands, dtype=np.float64)
        if self.cands.ndim != 2 or self.cands.shape[1] != 3:
            raise ValueError(f"roof views: candidates must be (m, 3), got {self.cands.shape}")
        pts = np.asarray(points, dtype=np.float64)
        nrm = np.asarray(normals, dtype=np.float64)
        if pts.shape != nrm.shape or pts.ndim != 2 or pts.shape[1] != 3:
            raise ValueError(f"roof views: points {pts.shape} and normals {nrm.shape} must be "
                             "the same (n, 3)")
        self.k = int(k)
        self.r_neib = float(r_neib_m)
        self.spacing = float(spacing_m)
        self.tree = cKDTree(self.cands)
        cols = np.unique(np.round(self.cands[:, :2], 6), axis=0)
        self.cols = cols
        self.col_tree = cKDTree(cols)
        z_top_cand = float(self.cands[:, 2].max()) if len(self.cands) else 0.0
        up = nrm[:, 2] >= math.cos(math.radians(normal_max_deg))
        roof = pts[up]
        self.z_view = np.full(len(cols), np.nan)
        if len(roof) and len(cols):
            radius = d_view_m * tan_half_v
            near = cKDTree(roof[:, :2]).query_ball_point(cols, r=radius)
            for j, ii in enumerate(near):
                if ii:
                    self.z_view[j] = min(float(roof[ii, 2].max()) + d_view_m, z_top_cand)

    def height_at(self, xy: FloatArray) -> float:
        """Roof view height of the column nearest xy (NaN: no upward-facing surface near it)."""
        _, j = self.col_tree.query(np.asarray(xy, dtype=np.float64)[:2])
        return float(self.z_view[int(j)])

    def extra(self, v_ext: FloatArray, usable: np.ndarray, closed: set[int], current: int
              ) -> IntArray:
        """The at most k usable, not closed candidates nearest v_ext's roof view point within
        r_neib (none where the column has no roof view height or v_ext is within a lattice
        spacing of it)."""
        z = self.height_at(v_ext)
        if not math.isfinite(z) or abs(z - float(v_ext[2])) < self.spacing:
            return np.zeros(0, dtype=np.int64)
        centre = np.array([v_ext[0], v_ext[1], z])
        _, ii = self.tree.query(centre, k=self.k, distance_upper_bound=self.r_neib)
        ii = np.atleast_1d(ii)
        ii = ii[ii < len(self.cands)]
        return np.array([i for i in ii if usable[i] and i not in closed and i != current],
                        dtype=np.int64)


__all__ = ["RoofViews"]
