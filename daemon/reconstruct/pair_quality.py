"""Per-point geometry of one stereo pair: triangulation angle and incidence on the surface.

A photogrammetrist keeps a stereo point only where its geometry lets it be precise: the two rays
must meet at a useful angle (depth error per pixel of disparity grows as 1 / angle), and the
surface must not be seen at grazing incidence (SGM's fronto-parallel blocks smear a grazing
surface along the ray). Both are measured here from the pair itself, no truth involved:

- triangulation angle: between the rays from the two camera centres to the point;
- incidence: between the ray from the reference camera and the surface normal, the normal
  estimated from the pair's own points (central differences ``step_px`` apart in the rectified
  image: the cross product of the horizontal and vertical neighbours' differences).

Array contracts: ``x_img`` (h, w, 3) float64 metres in any frame whose origin is the reference
camera's centre, NaN where the pair has no point; points (n, 3) metres, centres (3,) metres.
"""

from __future__ import annotations

import numpy as np

from planner.arrays import FloatArray

_MAX_CELL = float(1 << 62)  # cell indices must fit int64


def incidence_deg_image(x_img: FloatArray, step_px: int) -> FloatArray:
    """(h, w) angle in degrees between each pixel's ray and its estimated surface normal
    (0: seen head-on, 90: grazing); NaN where a neighbour ``step_px`` away has no point."""
    if x_img.ndim != 3 or x_img.shape[2] != 3:
        raise ValueError(f"x_img must be (h, w, 3), got {x_img.shape}")
    if step_px < 1:
        raise ValueError(f"step_px must be >= 1, got {step_px}")
    h, w, _ = x_img.shape
    out = np.full((h, w), np.nan)
    s = step_px
    if h <= 2 * s or w <= 2 * s:
        return out
    dx = x_img[s:-s, 2 * s:] - x_img[s:-s, : -2 * s]
    dy = x_img[2 * s:, s:-s] - x_img[: -2 * s, s:-s]
    n = np.cross(dx, dy)
    ray = x_img[s:-s, s:-s]
    num = np.abs(np.einsum("ijk,ijk->ij", n, ray))
    den = np.linalg.norm(n, axis=2) * np.linalg.norm(ray, axis=2)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = num / den
    out[s:-s, s:-s] = np.degrees(np.arccos(np.clip(cos, 0.0, 1.0)))
    return out


def triangulation_angle_deg(points: FloatArray, c1: FloatArray, c2: FloatArray) -> FloatArray:
    """(n,) angle in degrees between the rays from ``c1`` and from ``c2`` to each point."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    r1 = pts - np.asarray(c1, dtype=np.float64).reshape(3)
    r2 = pts - np.asarray(c2, dtype=np.float64).reshape(3)
    den = np.linalg.norm(r1, axis=1) * np.linalg.norm(r2, axis=1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos = np.einsum("ij,ij->i", r1, r2) / den
    return np.asarray(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))


def depth_error_per_px_m(points: FloatArray, c1: FloatArray, c2: FloatArray,
                         focal_px: float) -> FloatArray:
    """(n,) predicted depth error of each point per pixel of disparity error, metres: the
    farther camera's GSD at the point divided by the sine of the triangulation angle."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    far = np.maximum(np.linalg.norm(pts - np.asarray(c1).reshape(3), axis=1),
                     np.linalg.norm(pts - np.asarray(c2).reshape(3), axis=1))
    sin = np.sin(np.radians(np.maximum(triangulation_angle_deg(pts, c1, c2), 1e-6)))
    return np.asarray(far / focal_px / sin)


def _cell_index(points: FloatArray, cell_m: float) -> tuple[FloatArray, np.ndarray]:
    """The points as (n, 3) float64 and the (n,) index of their cubic cell of edge ``cell_m``
    (the cells a grid from the origin makes), indices 0..cells-1."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if cell_m <= 0:
        raise ValueError(f"need cell_m > 0, got {cell_m}")
    cells = np.floor(pts / cell_m)
    if not np.isfinite(cells).all() or (len(pts) and np.abs(cells).max() >= _MAX_CELL):
        raise ValueError("points must be finite and within 2^62 cells of the origin")
    ijk = cells.astype(np.int64)
    order = np.lexsort((ijk[:, 2], ijk[:, 1], ijk[:, 0]))  # what np.unique(axis=0) gives, 5x faster
    first = np.r_[True, (np.diff(ijk[order], axis=0) != 0).any(axis=1)] if len(ijk) else \
        np.zeros(0, dtype=bool)
    inv = np.empty(len(ijk), dtype=np.int64)
    inv[order] = np.cumsum(first) - 1
    return pts, inv


def best_precision_mask(points: FloatArray, err_per_px_m: FloatArray, cell_m: float,
                        ratio: float) -> np.ndarray:
    """(n,) bool: the points whose ``err_per_px_m`` is within ``ratio`` of the best (smallest)
    one in their cubic cell of edge ``cell_m`` (the cells a grid from the origin makes), so
    that where precise points exist the imprecise ones over the same surface go, and where
    only imprecise ones exist they stay."""
    if ratio < 1:
        raise ValueError(f"need ratio >= 1, got {ratio}")
    pts, inv = _cell_index(points, cell_m)
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    err = np.asarray(err_per_px_m, dtype=np.float64).reshape(-1)
    best = np.full(int(inv.max()) + 1, np.inf)
    np.minimum.at(best, inv, err)
    return np.asarray(err <= ratio * best[inv])


def best_pairs_mask(points: FloatArray, err_per_px_m: FloatArray, pair_id: np.ndarray,
                    cell_m: float, n_pairs: int) -> np.ndarray:
    """(n,) bool: the points of the ``n_pairs`` stereo pairs most precise in their cell (cubic,
    edge ``cell_m``, as ``best_precision_mask``); a pair's precision in a cell is its smallest
    ``err_per_px_m`` there, ties go to the lower ``pair_id`` (n,) int. Unlike a ratio of the
    best, this leaves every cell that many pairs wherever that many see it, so a vote of
    several pairs downstream has pairs to count."""
    if n_pairs < 1:
        raise ValueError(f"need n_pairs >= 1, got {n_pairs}")
    pts, inv = _cell_index(points, cell_m)
    pid = np.asarray(pair_id).reshape(-1)
    err = np.asarray(err_per_px_m, dtype=np.float64).reshape(-1)
    if len(pid) != len(pts) or len(err) != len(pts):
        raise ValueError(f"need one err and pair id per point, got {len(err)}, {len(pid)} for "
                         f"{len(pts)} points")
    if len(pts) == 0:
        return np.zeros(0, dtype=bool)
    _, pid_dense = np.unique(pid, return_inverse=True)
    n_pid = int(pid_dense.max()) + 1
    groups, g_inv = np.unique(inv * n_pid + pid_dense.reshape(-1), return_inverse=True)
    g_inv = g_inv.reshape(-1)
    g_err = np.full(len(groups), np.inf)
    np.minimum.at(g_err, g_inv, err)
    g_cell = groups // n_pid
    order = np.lexsort((groups, g_err, g_cell))  # by cell, then precision, then pair id
    cell_sorted = g_cell[order]
    starts = np.r_[0, np.flatnonzero(np.diff(cell_sorted)) + 1]
    rank_sorted = np.arange(len(order)) - np.repeat(starts, np.diff(np.r_[starts, len(order)]))
    rank = np.empty(len(groups), dtype=np.int64)
    rank[order] = rank_sorted
    return np.asarray(rank[g_inv] < n_pairs)
