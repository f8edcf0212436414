"""CPU dense stage: OpenCV semi-global matching on rectified pairs, fused on a voxel grid.

COLMAP's PatchMatch stereo needs CUDA (``pycolmap.has_cuda`` is false on our machines), so the
dense cloud comes from OpenCV (``cv2.StereoSGBM``, Hirschmuller's semi-global matching), on the
poses the sparse stage refined:

1. stereo partners: for each photo the ``pairs_per_image`` partners (by the pose-based overlap
   of ``sparse.overlap_matrix``) whose baseline / depth ratio lies in
   [``min_base_depth_ratio``, ``max_base_depth_ratio``] and whose optical axes differ by at most
   ``max_view_angle_deg``, preferring a ratio near 0.15; depth is the median depth of the sparse
   points the photo sees;
2. ``cv2.stereoRectify`` (zero disparity at the principal points); a pair whose baseline is
   mostly vertical in the image is transposed after rectification so that SGM always searches
   along rows;
3. the disparity search range is taken from the sparse points projected into both rectified
   images (2nd-98th percentile, widened by 16 px), so no scene depth is assumed;
4. SGM with a left-right check (``disp12MaxDiff`` 1), a uniqueness ratio and speckle filtering;
   pixels whose block has almost no texture (grey standard deviation under
   ``min_texture_std``) are dropped, as StereoBM's texture threshold does;
5. ``cv2.triangulatePoints`` with the rectified projections, back to ENU; per-point geometry
   (``pair_quality``): points whose rays meet at less than ``min_point_triangulation_deg``,
   whose surface is seen more grazing than ``max_incidence_deg``, or whose depth error per pixel
   of disparity exceeds ``max_depth_error_per_px_gsd`` GSD are dropped (each off by default);
6. multi-view depth check (``consistency``, when ``min_consistent_pairs`` > 0): a point is kept
   when that many other pairs' depth maps agree with it and no more see through it than agree;
7. fusion: points fall into voxels of ``fuse_voxel_gsd`` x GSD (at the planner's d_max); a voxel
   is kept when at least ``min_pairs_per_voxel`` different stereo pairs put a point in it (the
   multi-view agreement that keeps single-pair mismatches out); its point is the mean.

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
    best_precision_mask,
    depth_error_per_px_m,
    incidence_deg_image,
    triangulation_angle_deg,
)
from daemon.reconstruct.params import DenseParams
from daemon.reconstruct.views import Intrinsics, View
from planner.arrays import FloatArray

log = logging.getLogger(__name__)

_PREFERRED_RATIO = 0.15
_MIN_SPARSE_IN_PAIR = 12  # sparse points a pair must see to set its disparity range
_DISP_MARGIN_PX = 16
_MAX_DISP_RANGE_PX = 256
_NONE = (np.zeros((0, 3)), np.zeros(0))
_BITS = 21
_OFF = 1 << (_BITS - 1)


@dataclass
class DenseResult:
    """points (n, 3) fused ENU; support (n,) stereo pairs per voxel; n_pairs used; pairs."""

    points: FloatArray
    support: np.ndarray
    n_pairs: int
    pairs: list[tuple[str, str]]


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
        if inside.sum() >= _MIN_SPARSE_IN_PAIR:
            depth[i] = float(np.median(pc[front][inside, 2]))
    cos_max = math.cos(math.radians(params.max_view_angle_deg))
    chosen: set[tuple[int, int]] = set()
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
            cands.append((abs(math.log(ratio / _PREFERRED_RATIO)) - float(sym[i, j]), j))
        for _, j in sorted(cands)[: params.pairs_per_image]:
            key = (min(i, j), max(i, j))
            if key not in chosen:
                chosen.add(key)
                out.append((i, j))
    return out


def _pair_points(img1: np.ndarray, img2: np.ndarray, m1: FloatArray, m2: FloatArray,
                 intr: Intrinsics, sparse_pts: FloatArray, params: DenseParams,
                 gsd_m: float) -> tuple[FloatArray, FloatArray]:
    """Triangulated ENU points of one rectified pair ((n, 3), maybe empty), those whose
    geometry passes the per-point filters (``pair_quality``; ``gsd_m`` the GSD at d_max), and
    their depth error per pixel of disparity (n,) metres."""
    k = intr.matrix()
    size = (intr.width_px, intr.height_px)
    r1, t1 = _split(m1)
    r2, t2 = _split(m2)
    rel_r = r2 @ r1.T
    rel_t = t2 - rel_r @ t1
    no_dist = np.zeros(5)
    rr1, rr2, p1, p2, _q, _, _ = cv2.stereoRectify(k, no_dist, k, no_dist, size, rel_r,
                                                   rel_t.reshape(3, 1),
                                                   flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    vertical = abs(p2[1, 3]) > abs(p2[0, 3])
    axis = 1 if vertical else 0
    # disparity range from the sparse points seen in both rectified images
    pc1 = sparse_pts @ r1.T + t1
    front = pc1[:, 2] > 0
    xr = pc1[front] @ rr1.T  # rectified camera-1 frame
    h1 = xr @ p1[:, :3].T + p1[:, 3]
    h2 = xr @ p2[:, :3].T + p2[:, 3]
    ok = (h1[:, 2] > 0) & (h2[:, 2] > 0)
    u1 = h1[ok, :2] / h1[ok, 2:]
    u2 = h2[ok, :2] / h2[ok, 2:]
    inside = (u1[:, 0] >= 0) & (u1[:, 0] < size[0]) & (u1[:, 1] >= 0) & (u1[:, 1] < size[1])
    if inside.sum() < _MIN_SPARSE_IN_PAIR:
        return _NONE
    disp = u1[inside, axis] - u2[inside, axis]
    lo, hi = np.percentile(disp, [2, 98])
    dmin = math.floor(lo) - _DISP_MARGIN_PX
    ndisp = math.ceil((hi - lo + 2 * _DISP_MARGIN_PX) / 16.0) * 16
    if ndisp > _MAX_DISP_RANGE_PX:
        return _NONE
    map1 = cv2.initUndistortRectifyMap(k, no_dist, rr1, p1, size, cv2.CV_32FC1)
    map2 = cv2.initUndistortRectifyMap(k, no_dist, rr2, p2, size, cv2.CV_32FC1)
    a = cv2.remap(img1, map1[0], map1[1], cv2.INTER_LINEAR, borderValue=0)
    b = cv2.remap(img2, map2[0], map2[1], cv2.INTER_LINEAR, borderValue=0)
    valid_a = cv2.remap(np.full_like(img1, 255), map1[0], map1[1], cv2.INTER_NEAREST,
                        borderValue=0) > 0
    if vertical:
        a, b, valid_a = a.T.copy(), b.T.copy(), valid_a.T.copy()
    bs = params.block_size_px
    if a.shape[1] - (dmin + ndisp) <= bs // 2 or dmin <= -a.shape[1]:
        return _NONE  # the search range leaves no column to match (SGM's rule)
    sgm = cv2.StereoSGBM.create(minDisparity=dmin, numDisparities=ndisp, blockSize=bs,
                                P1=8 * bs * bs, P2=32 * bs * bs, disp12MaxDiff=1,
                                uniquenessRatio=params.uniqueness_ratio,
                                speckleWindowSize=100, speckleRange=2,
                                mode=cv2.STEREO_SGBM_MODE_SGBM)
    d = sgm.compute(a, b).astype(np.float32) / 16.0
    af = a.astype(np.float32)
    mean = cv2.blur(af, (bs, bs))
    std = np.sqrt(np.maximum(cv2.blur(af * af, (bs, bs)) - mean * mean, 0.0))
    good = (d >= dmin) & valid_a & (std >= params.min_texture_std)
    rows, cols = np.nonzero(good)
    dd = d[rows, cols]
    if vertical:  # transposed: row index is rectified x, column is rectified y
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
        x_img = np.full((*d.shape, 3), np.nan)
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


def _voxel_keys(pts: FloatArray, voxel_m: float) -> np.ndarray:
    ijk = np.floor(pts / voxel_m).astype(np.int64) + _OFF
    ijk = np.clip(ijk, 0, (1 << _BITS) - 1)
    return (ijk[:, 0] << (2 * _BITS)) | (ijk[:, 1] << _BITS) | ijk[:, 2]


def run_dense(views: list[View], intr: Intrinsics, image_dir: Path,
              poses: dict[str, FloatArray], overlap: FloatArray, sparse_pts: FloatArray,
              gsd_m: float, params: DenseParams) -> DenseResult:
    """Dense cloud of the photos (see the module docstring); ``gsd_m`` the GSD at d_max."""
    pairs = stereo_pairs(views, poses, overlap, sparse_pts, intr, params)
    clouds: list[PairCloud] = []
    for i, j in pairs:
        vi, vj = views[i], views[j]
        a = cv2.imread(str(image_dir / f"{vi.name}.png"), cv2.IMREAD_GRAYSCALE)
        b = cv2.imread(str(image_dir / f"{vj.name}.png"), cv2.IMREAD_GRAYSCALE)
        if a is None or b is None:
            continue
        pts, err_px = _pair_points(a, b, poses[vi.name], poses[vj.name], intr, sparse_pts,
                                   params, gsd_m)
        if len(pts):
            clouds.append(PairCloud(i, poses[vi.name], pts, err_px))
    log.info("dense: %d stereo pairs, %d with points", len(pairs), len(clouds))
    names = [(views[i].name, views[j].name) for i, j in pairs]
    if math.isfinite(params.precision_ratio) and clouds:
        clouds = _best_precision(clouds, params.precision_cell_gsd * gsd_m, params)
    if params.min_consistent_pairs > 0 and clouds:
        clouds = _consistent(clouds, overlap, intr, params)
    pts, sup = _fuse(clouds, params.fuse_voxel_gsd * gsd_m, params)
    return DenseResult(pts, sup, len(pairs), names)


def _best_precision(clouds: list[PairCloud], cell_m: float,
                    params: DenseParams) -> list[PairCloud]:
    """The clouds cut to the points within ``precision_ratio`` of the best depth precision in
    their cell, over all pairs together (``pair_quality.best_precision_mask``)."""
    keep = best_precision_mask(np.concatenate([c.points for c in clouds]),
                               np.concatenate([c.err_per_px_m for c in clouds]), cell_m,
                               params.precision_ratio)
    out, at = [], 0
    for c in clouds:
        k = keep[at:at + len(c.points)]
        at += len(c.points)
        out.append(PairCloud(c.ref, c.cam_from_world, c.points[k], c.err_per_px_m[k]))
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
        out.append(PairCloud(c.ref, c.cam_from_world, c.points[keep], c.err_per_px_m[keep]))
    log.info("dense: multi-view check kept %d of %d points", n_out, n_in)
    return out


def _fuse(clouds: list[PairCloud], voxel_m: float,
          params: DenseParams) -> tuple[FloatArray, np.ndarray]:
    """Voxel fusion (see the module docstring): points (n, 3) and their support (n,)."""
    keys_all, sums_all, cnt_all = [], [], []
    for c in clouds:
        if len(c.points) == 0:
            continue
        keys = _voxel_keys(c.points, voxel_m)
        uk, inv, cnt = np.unique(keys, return_inverse=True, return_counts=True)
        sums = np.zeros((uk.size, 3))
        np.add.at(sums, inv, c.points)
        keys_all.append(uk)
        sums_all.append(sums)
        cnt_all.append(cnt)
    if not keys_all:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64)
    keys = np.concatenate(keys_all)
    uk, inv, support = np.unique(keys, return_inverse=True, return_counts=True)
    sums = np.zeros((uk.size, 3))
    np.add.at(sums, inv, np.concatenate(sums_all))
    n_in = np.zeros(uk.size)
    np.add.at(n_in, inv, np.concatenate(cnt_all).astype(np.float64))
    keep = support >= params.min_pairs_per_voxel
    pts = sums[keep] / n_in[keep, None]
    sup = support[keep]
    if len(pts) > params.max_points:
        order = np.argsort(-sup, kind="stable")[: params.max_points]
        pts, sup = pts[order], sup[order]
    return pts, sup
