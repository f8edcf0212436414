"""CPU dense stage: OpenCV semi-global matching on rectified pairs, fused on a voxel grid.

COLMAP's PatchMatch stereo needs CUDA (``pycolmap.has_cuda`` is false on our machines), so the
dense cloud comes from OpenCV (``cv2.StereoSGBM``, Hirschmuller's semi-global matching), on the
poses the sparse stage refined:

1. stereo partners: for each photo the ``pairs_per_image`` best partners (by the pose-based
   overlap of ``sparse.overlap_matrix``) whose baseline / depth ratio lies in
   [``min_base_depth_ratio``, ``max_base_depth_ratio``] and whose optical axes differ by at most
   ``max_view_angle_deg``, preferring a ratio near ``preferred_base_depth_ratio``; depth is
   the median depth of the sparse points the photo sees; a candidate SGM cannot match
   (``stereo_match.rectify_pair``: too few shared sparse points, or a disparity range over
   ``max_disparity_range_px``) takes no slot, the next candidate does;
2. rectification (``cv2.stereoRectify``'s rotations; each rectified photo framed on its whole
   footprint at the photos' focal length, ``stereo_match._framing``) and the disparity range
   from the sparse points (``stereo_match``); SGM
   searches from the pair's own minimum disparity (the second image shifted by it), so a large
   disparity offset costs no image columns;
3. (part of ``stereo_match.match_pair``) a matched pixel must have a match inside the second
   photo and the disparity sign of a point in front of both cameras, at least
   ``min_disparity_px`` (near-infinite points are dropped);
4. SGM with a left-right check (``disp12MaxDiff`` 1), a uniqueness ratio and speckle filtering;
   pixels whose block has almost no texture (grey standard deviation under
   ``min_texture_std``) are dropped, as StereoBM's texture threshold does;
5. ``cv2.triangulatePoints`` with the rectified projections, back to ENU; per-point geometry
   (``pair_quality``): points whose rays meet at less than ``min_point_triangulation_deg``,
   whose surface is seen more grazing than ``max_incidence_deg``, or whose depth error per pixel
   of disparity exceeds ``max_depth_error_per_px_gsd`` GSD are dropped (each off by default);
6. best-precision selection (``pair_quality``; off when ``precision_ratio`` is inf): in every
   cell of ``precision_cell_gsd`` x GSD, over all pairs together, a point is kept when its
   depth error per pixel is within ``precision_ratio`` of the best one there, *or* when its
   pair is one of the ``precision_min_pairs`` (3) most precise pairs there (a pair's
   precision in a cell: its best point's; ties to the earlier pair). The ratio keeps the
   far views' points out where close ones see the same surface; alone, where one close pair
   sees a cell, it kept that pair only and the 2-pair vote of step 8 then dropped the surface
   it measured best (demo building 1, walls E / W: every sample had raw points of >= 5 pairs
   near it). The floor keeps the redundancy the vote needs, as a photogrammetrist asks of
   every point (at least one check), one pair more than the vote since a pair need not reach
   every voxel of the cell. Chosen on all three plans of demo building 1 alike (ours, oblique,
   TSP: completeness down at no threshold for any, ours +9 points at 2 GSD, Error 95 at most
   +3 %; docs/benchmarks.md, h-dense7) over the k best pairs alone, a vote counting the pairs
   before the selection and a wider ratio (each raised some plan's Error 95 by 12-58 %);
7. multi-view depth check (``consistency``, when ``min_consistent_pairs`` > 0): a point is kept
   when that many other pairs' depth maps agree with it and no more see through it than agree;
8. fusion: points fall into voxels of ``fuse_voxel_gsd`` x GSD (at the planner's d_max); a voxel
   is kept when at least ``min_pairs_per_voxel`` different stereo pairs put a point in it (the
   multi-view agreement that keeps single-pair mismatches out); its point is the mean.

Provenance (``DenseResult.pair_index``, read only for diagnosis; no point or score depends on
it): each fused point's *main pair*, the stereo pair with the most points in its voxel (ties to
the earlier pair in the table), as an index into ``DenseResult.pairs``.

Array contracts: points (n, 3) float64 metres ENU; ``cam_from_world`` (3, 4) per photo name.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from daemon.reconstruct.consistency import PairCloud, keep_mask, vote_counts
from daemon.reconstruct.pair_quality import (
    best_pairs_mask,
    best_precision_mask,
    depth_error_per_px_m,
    incidence_deg_image,
    triangulation_angle_deg,
)
from daemon.reconstruct.params import DenseParams
from daemon.reconstruct.stereo_match import PairRect, match_pair, rectify_pair
from daemon.reconstruct.views import Intrinsics, View
from planner.arrays import FloatArray

log = logging.getLogger(__name__)

_NONE = (np.zeros((0, 3)), np.zeros(0))
_BITS = 21
_OFF = 1 << (_BITS - 1)


@dataclass
class DenseResult:
    """points (n, 3) fused ENU; support (n,) stereo pairs per voxel; n_pairs chosen; pairs:
    the pair table, (first, second) photo names per chosen pair in ``stereo_pairs``' order;
    pair_index (n,) int64: each point's main pair (the pair with the most points in its voxel,
    ties to the earlier pair), an index into ``pairs``."""

    points: FloatArray
    support: np.ndarray
    n_pairs: int
    pairs: list[tuple[str, str]]
    pair_index: np.ndarray


def _split(m: FloatArray) -> tuple[FloatArray, FloatArray]:
    return m[:, :3], m[:, 3]


def _center(m: FloatArray) -> FloatArray:
    r, t = _split(m)
    return np.asarray(-r.T @ t)


def stereo_pairs(views: list[View], poses: dict[str, FloatArray], overlap: FloatArray,
                 sparse_pts: FloatArray, intr: Intrinsics,
                 params: DenseParams) -> list[tuple[int, int]]:
    """Stereo partners (i, j), ordered, deduplicated as unordered pairs (see the docstring)."""
    names = [v.name for v in views]
    have = [n in poses for n in names]
    depth = np.full(len(views), np.nan)
    k = intr.matrix()
    for i, n in enumerate(names):
        if not have[i]:
            continue
        r, t = _split(poses[n])
        pc = sparse_pts @ r.T + t
        front = pc[:, 2] > 0
        uv = (pc[front] @ k.T)
        uv = uv[:, :2] / uv[:, 2:]
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < intr.width_px) & (uv[:, 1] >= 0) & \
            (uv[:, 1] < intr.height_px)
        if inside.sum() >= params.min_shared_sparse_points:
            depth[i] = float(np.median(pc[front][inside, 2]))
    cos_max = math.cos(math.radians(params.max_view_angle_deg))
    chosen: set[tuple[int, int]] = set()
    verdict: dict[tuple[int, int], str] = {}
    out = []
    sym = np.minimum(overlap, overlap.T)
    for i in range(len(views)):
        if not np.isfinite(depth[i]):
            continue
        ri, _ = _split(poses[names[i]])
        ci = _center(poses[names[i]])
        cands = []
        for j in (int(x) for x in np.flatnonzero(sym[i] > 0)):
            if j == i or not have[j]:
                continue
            rj, _ = _split(poses[names[j]])
            ratio = float(np.linalg.norm(_center(poses[names[j]]) - ci)) / depth[i]
            if not params.min_base_depth_ratio <= ratio <= params.max_base_depth_ratio:
                continue
            if float(ri[2] @ rj[2]) < cos_max:
                continue
            cands.append((abs(math.log(ratio / params.preferred_base_depth_ratio))
                          - float(sym[i, j]), j))
        filled = 0
        for _, j in sorted(cands):  # best first; only pairs SGM can match take a slot
            if filled >= params.pairs_per_image:
                break
            key = (min(i, j), max(i, j))
            if key in chosen:
                filled += 1
                continue
            if key not in verdict:
                _rect, why = rectify_pair(poses[names[i]], poses[names[j]], intr, sparse_pts,
                                          params)
                verdict[key] = why
            if verdict[key] != "ok":
                continue
            filled += 1
            chosen.add(key)
            out.append((i, j))
    skipped = [w for w in verdict.values() if w != "ok"]
    log.info("dense: %d stereo pairs chosen; partners skipped: %d with under %d shared sparse "
             "points, %d with a disparity range over %d px, %d whose photos cannot be framed",
             len(out), skipped.count("few_sparse"), params.min_shared_sparse_points,
             skipped.count("wide_range"), params.max_disparity_range_px,
             skipped.count("unframeable"))
    return out


def _pair_points(img1: np.ndarray, img2: np.ndarray, m1: FloatArray, m2: FloatArray,
                 intr: Intrinsics, sparse_pts: FloatArray, params: DenseParams,
                 gsd_m: float, rect: PairRect | None = None) -> tuple[FloatArray, FloatArray]:
    """Triangulated ENU points of one rectified pair ((n, 3), maybe empty), those whose
    geometry passes the per-point filters (``pair_quality``; ``gsd_m`` the GSD at d_max), and
    their depth error per pixel of disparity (n,) metres. ``rect``: the pair's rectification
    (``stereo_match.rectify_pair``), computed here when not given."""
    r1, t1 = _split(m1)
    if rect is None:
        rect, _why = rectify_pair(m1, m2, intr, sparse_pts, params)
        if rect is None:
            return _NONE
    rows, cols, dd = match_pair(img1, img2, rect, intr, params)
    p1, p2, rr1 = rect.p1, rect.p2, rect.rr1
    shape = rect.size_px if rect.vertical else (rect.size_px[1], rect.size_px[0])
    if rect.vertical:  # transposed: row index is rectified x, column is rectified y
        x1, y1 = rows.astype(np.float64), cols.astype(np.float64)
        x2, y2 = x1, y1 - dd
    else:
        x1, y1 = cols.astype(np.float64), rows.astype(np.float64)
        x2, y2 = x1 - dd, y1
    if x1.size == 0:
        return _NONE
    hom = cv2.triangulatePoints(p1, p2, np.stack([x1, y1]), np.stack([x2, y2]))
    xr = (hom[:3] / hom[3]).T
    zr = xr[:, 2]
    keep = np.isfinite(xr).all(axis=1) & (zr > 0)
    if params.max_incidence_deg < 90.0:  # grazing surfaces: normals from the pair's own points
        x_img = np.full((*shape, 3), np.nan)
        x_img[rows[keep], cols[keep]] = xr[keep]
        inc = incidence_deg_image(x_img, params.normal_step_px)[rows, cols]
        keep &= inc <= params.max_incidence_deg  # NaN (no neighbours) is dropped too
    x_cam1 = xr[keep] @ rr1  # rr1^T applied to each row
    pts = np.asarray((x_cam1 - t1) @ r1)  # r1^T (x - t1)
    c1, c2 = _center(m1), _center(m2)
    keep_pt = triangulation_angle_deg(pts, c1, c2) >= params.min_point_triangulation_deg
    err_px = depth_error_per_px_m(pts, c1, c2, intr.focal_px)
    keep_pt &= err_px <= params.max_depth_error_per_px_gsd * gsd_m
    return pts[keep_pt], err_px[keep_pt]


def _voxel_keys(pts: FloatArray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(m,) int64 keys of the points' voxels and the (n,) bool mask of the points that have
    one: finite and within the key grid (+-2^20 voxels of the origin); others have no voxel
    (cast to int64 they would wrap or clip onto the grid's edge and fuse there)."""
    ijk_f = np.floor(pts / voxel_m)
    ok = np.isfinite(ijk_f).all(axis=1) & (np.abs(ijk_f) < _OFF).all(axis=1)
    ijk = ijk_f[ok].astype(np.int64) + _OFF
    keys = (ijk[:, 0] << (2 * _BITS)) | (ijk[:, 1] << _BITS) | ijk[:, 2]
    return np.asarray(keys), np.asarray(ok, dtype=bool)


def run_dense(views: list[View], intr: Intrinsics, image_dir: Path,
              poses: dict[str, FloatArray], overlap: FloatArray, sparse_pts: FloatArray,
              gsd_m: float, params: DenseParams) -> DenseResult:
    """Dense cloud of the photos (see the module docstring); ``gsd_m`` the GSD at d_max."""
    pairs = stereo_pairs(views, poses, overlap, sparse_pts, intr, params)
    clouds: list[PairCloud] = []
    for k, (i, j) in enumerate(pairs):
        vi, vj = views[i], views[j]
        a = cv2.imread(str(image_dir / f"{vi.name}.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(image_dir / f"{vj.name}.png"), cv2.IMREAD_GRAYSCALE)
        if a is None or b is None:
            continue
        pts, err_px = _pair_points(a, b, poses[vi.name], poses[vj.name], intr, sparse_pts,
                                   params, gsd_m)
        if len(pts):
            clouds.append(PairCloud(i, poses[vi.name], pts, err_px, k))
    log.info("dense: %d stereo pairs, %d with points", len(pairs), len(clouds))
    names = [(views[i].name, views[j].name) for i, j in pairs]
    clouds = select_precise(clouds, gsd_m, params)
    if params.min_consistent_pairs > 0 and clouds:
        clouds = _consistent(clouds, overlap, intr, params)
    pts, sup, main = fuse_voxels_with_pairs(clouds, params.fuse_voxel_gsd * gsd_m, params)
    return DenseResult(pts, sup, len(pairs), names, main)


def select_precise(clouds: list[PairCloud], gsd_m: float,
                   params: DenseParams) -> list[PairCloud]:
    """The clouds cut to the points the best-precision selection keeps (step 6 of the module
    docstring; all of them when ``precision_ratio`` is inf): in each cell of
    ``precision_cell_gsd`` x ``gsd_m``, over all pairs together, those within
    ``precision_ratio`` of the best depth precision there and those of the
    ``precision_min_pairs`` most precise pairs there (``pair_quality``)."""
    if not math.isfinite(params.precision_ratio) or not clouds:
        return clouds
    cell_m = params.precision_cell_gsd * gsd_m
    pts = np.concatenate([c.points for c in clouds])
    err = np.concatenate([c.err_per_px_m for c in clouds])
    keep = best_precision_mask(pts, err, cell_m, params.precision_ratio)
    if params.precision_min_pairs > 0:
        pair_id = np.concatenate([np.full(len(c.points), k) for k, c in enumerate(clouds)])
        keep |= best_pairs_mask(pts, err, pair_id, cell_m, params.precision_min_pairs)
    out, at = [], 0
    for c in clouds:
        k = keep[at:at + len(c.points)]
        at += len(c.points)
        out.append(PairCloud(c.ref, c.cam_from_world, c.points[k], c.err_per_px_m[k], c.pair))
    log.info("dense: best-precision selection kept %d of %d points", int(keep.sum()), keep.size)
    return out


def _consistent(clouds: list[PairCloud], overlap: FloatArray, intr: Intrinsics,
                params: DenseParams) -> list[PairCloud]:
    """The clouds cut to the points that pass the multi-view depth check (``consistency``),
    each checked against the pairs whose reference photos overlap its own."""
    sym = np.maximum(overlap, overlap.T)
    refs = [c.ref for c in clouds]
    neighbours = [[p for p, rp in enumerate(refs) if p != q and (rp == rq or sym[rq, rp] > 0)]
                  for q, rq in enumerate(refs)]
    votes = vote_counts(clouds, intr, params.consistency_rel_tol, params.consistency_abs_tol_m,
                        neighbours)
    out, n_in, n_out = [], 0, 0
    for c, (agree, through) in zip(clouds, votes, strict=True):
        keep = keep_mask(agree, through, params.min_consistent_pairs)
        n_in += len(c.points)
        n_out += int(keep.sum())
        out.append(PairCloud(c.ref, c.cam_from_world, c.points[keep], c.err_per_px_m[keep],
                             c.pair))
    log.info("dense: multi-view check kept %d of %d points", n_out, n_in)
    return out


def fuse_voxels(clouds: list[PairCloud], voxel_m: float,
                params: DenseParams) -> tuple[FloatArray, np.ndarray]:
    """Voxel fusion (step 8 of the module docstring): points (n, 3) ENU, the mean of each kept
    voxel's points, and their support (n,): the stereo pairs with a point in the voxel (each
    cloud counts as one pair)."""
    pts, sup, _main = fuse_voxels_with_pairs(clouds, voxel_m, params)
    return pts, sup


def fuse_voxels_with_pairs(clouds: list[PairCloud], voxel_m: float,
                           params: DenseParams) -> tuple[FloatArray, np.ndarray, np.ndarray]:
    """``fuse_voxels``' points and support, and each point's main pair (n,) int64: the
    ``pair`` of the cloud with the most points in the voxel, ties to the earlier cloud."""
    keys_all, sums_all, cnt_all, pair_all = [], [], [], []
    for c in clouds:
        if len(c.points) == 0:
            continue
        keys, ok = _voxel_keys(c.points, voxel_m)
        if not ok.all():
            log.debug("dense: %d points off the voxel grid dropped", int((~ok).sum()))
        uk, inv, cnt = np.unique(keys, return_inverse=True, return_counts=True)
        sums = np.zeros((uk.size, 3))
        np.add.at(sums, inv, c.points[ok])
        keys_all.append(uk)
        sums_all.append(sums)
        cnt_all.append(cnt)
        pair_all.append(np.full(uk.size, c.pair, dtype=np.int64))
    if not keys_all:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64)
    keys = np.concatenate(keys_all)
    uk, inv, support = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((uk.size, 3))
    np.add.at(sums, inv, np.concatenate(sums_all))
    cnt_cat = np.concatenate(cnt_all)
    n_in = np.zeros(uk.size)
    np.add.at(n_in, inv, cnt_cat.astype(np.float64))
    # main pair: per voxel the entry with the most points, the earliest cloud on ties
    order = np.lexsort((np.arange(inv.size), -cnt_cat, inv))
    first = np.ones(order.size, dtype=bool)
    first[1:] = inv[order][1:] != inv[order][:-1]
    main = np.empty(uk.size, dtype=np.int64)
    main[inv[order][first]] = np.concatenate(pair_all)[order][first]
    keep = support >= params.min_pairs_per_voxel
    pts = sums[keep] / n_in[keep, None]
    sup = support[keep]
    main = main[keep]
    if len(pts) > params.max_points:
        order = np.argsort(-sup, kind="stable")[: params.max_points]
        pts, sup, main = pts[order], sup[order], main[order]
    return pts, sup, main
