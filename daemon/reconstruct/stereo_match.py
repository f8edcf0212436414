"""One stereo pair: rectification, its disparity search range, and SGM over that range.

- ``rectify_pair``: ``cv2.stereoRectify``'s rotations, each rectified photo framed on its own
  whole footprint (``_framing``: the photos' focal length, reduced to keep the area within
  ``max_rect_area_ratio`` photos; rows shared, so epipolar lines line up; the framing's offset
  is part of the disparity); a pair whose baseline is mostly vertical in the image is matched
  transposed, so that SGM always searches along rows. The disparity search range comes from
  the sparse points projected into both rectified images (2nd-98th percentile, widened by
  ``disparity_margin_px`` on each side, rounded up to SGM's multiple of 16), so no scene depth
  is assumed. A pair is not matched (``None``) when a photo's footprint cannot be framed (its
  border over 80 deg off the rectified axis: the epipole in or near the photo), when fewer
  than ``min_shared_sparse_points`` sparse points fall in both rectified images, or when the
  range is wider than ``max_disparity_range_px``.
- ``match_pair``: SGM searches *from the pair's own minimum disparity* ``dmin``: the second
  image is shifted by ``dmin`` columns (and both padded on the left by the range), so that
  OpenCV's search starts at 0. OpenCV leaves the first ``minDisparity + numDisparities``
  columns (and, for a negative ``minDisparity``, the last ``-minDisparity``) unmatched; with the
  shift that border falls in the padding, and every pixel whose match lies inside the second
  image is searched, however large the pair's disparity offset. The same rule for every pair
  of every method.

Array contracts: images (h, w) uint8 grey; ``cam_from_world`` (3, 4) float64; sparse points
(n, 3) float64 metres in the world frame of the poses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from daemon.reconstruct.params import DenseParams
from daemon.reconstruct.views import Intrinsics
from planner.arrays import FloatArray

_SGM_STEP_PX = 16  # OpenCV: numDisparities must be a multiple of 16
_SGM_SUBPIXEL = 16.0  # OpenCV: disparities come as fixed point, 4 fractional bits
#: DenseParams.sgm_mode -> OpenCV's StereoSGBM mode
_SGM_MODES = {"sgbm": cv2.STEREO_SGBM_MODE_SGBM, "hh": cv2.STEREO_SGBM_MODE_HH}
_RANGE_PERCENTILES = (2.0, 98.0)
_BORDER_SAMPLES = 32  # points per side of a photo's border for its rectified footprint
_MAX_RAY_DEG = 80.0  # border rays farther than this from the rectified axis are not framed


@dataclass(frozen=True)
class PairRect:
    """Rectification of one pair: ``rr1``/``rr2`` (3, 3) rotations, ``p1``/``p2`` (3, 4)
    rectified projections, ``size_px`` (width, height) of both rectified images, ``vertical``
    (matched transposed), SGM range [``dmin_px``, ``dmin_px + ndisp_px``), ``offset_px`` the
    part of every disparity that is the two images' framing (principal points 1 - 2 along the
    search axis; the geometric disparity is ``d - offset_px``), ``n_shared`` sparse points in
    both rectified images."""

    rr1: FloatArray
    rr2: FloatArray
    p1: FloatArray
    p2: FloatArray
    vertical: bool
    dmin_px: int
    ndisp_px: int
    n_shared: int
    size_px: tuple[int, int]
    offset_px: float = 0.0


def _footprint(k_inv: FloatArray, rr: FloatArray, size: tuple[int, int]
               ) -> tuple[FloatArray, FloatArray] | None:
    """(2,) lower and upper normalised rectified coordinates (x / z, y / z) of one photo's
    border seen through the rectifying rotation ``rr``; ``None`` when under half of the border
    lies within ``_MAX_RAY_DEG`` of the rectified axis (the epipole is in or near the photo:
    planar rectification cannot hold it)."""
    w, h = size
    t = np.linspace(0.0, 1.0, _BORDER_SAMPLES)
    u = np.concatenate([t * w, t * w, np.zeros_like(t), np.full_like(t, w)])
    v = np.concatenate([np.zeros_like(t), np.full_like(t, h), t * h, t * h])
    rays = rr @ (k_inv @ np.stack([u, v, np.ones_like(u)]))
    ok = rays[2] > math.cos(math.radians(_MAX_RAY_DEG)) * np.linalg.norm(rays, axis=0)
    if ok.mean() < 0.5:
        return None
    xy = rays[:2, ok] / rays[2, ok]
    return np.asarray(xy.min(axis=1)), np.asarray(xy.max(axis=1))


def _framing(intr: Intrinsics, rr1: FloatArray, rr2: FloatArray, axis: int,
             max_area_ratio: float) -> tuple[FloatArray, FloatArray, tuple[int, int]] | None:
    """Rectified intrinsics ``k1``, ``k2`` (3, 3) and the common image size (w, h) px that
    frame each photo's whole footprint (``_footprint``): across the search axis both share the
    rows both photos cover (epipolar lines must line up), along it each photo is framed on its
    own footprint (the framing's offset is part of the disparity, found from the sparse points);
    the focal length is the photos' own, reduced so that the area stays within
    ``max_area_ratio`` of a photo's. ``None``: a footprint cannot be framed or the photos share
    no rows."""
    k_inv = np.asarray(np.linalg.inv(intr.matrix()), dtype=np.float64)
    size = (intr.width_px, intr.height_px)
    fp1, fp2 = _footprint(k_inv, rr1, size), _footprint(k_inv, rr2, size)
    if fp1 is None or fp2 is None:
        return None
    other = 1 - axis
    lo_o, hi_o = max(fp1[0][other], fp2[0][other]), min(fp1[1][other], fp2[1][other])
    if hi_o <= lo_o:
        return None
    along = max(fp1[1][axis] - fp1[0][axis], fp2[1][axis] - fp2[0][axis])
    f = intr.focal_px
    area = (f * along) * (f * (hi_o - lo_o))
    cap = max_area_ratio * size[0] * size[1]
    if area > cap:
        f *= math.sqrt(cap / area)
    ext = [0, 0]
    ext[axis] = math.ceil(f * along)
    ext[other] = math.ceil(f * (hi_o - lo_o))
    ks = []
    for fp in (fp1, fp2):
        k = np.array([[f, 0.0, 0.0], [0.0, f, 0.0], [0.0, 0.0, 1.0]])
        k[axis, 2] = -f * fp[0][axis]
        k[other, 2] = -f * lo_o
        ks.append(k)
    return ks[0], ks[1], (max(ext[0], 1), max(ext[1], 1))


def rectify_pair(m1: FloatArray, m2: FloatArray, intr: Intrinsics, sparse_pts: FloatArray,
                 params: DenseParams) -> tuple[PairRect | None, str]:
    """The pair's rectification and disparity range, or ``None`` and why not
    (``"unframeable"``, ``"few_sparse"``, ``"wide_range"``); the reason is ``"ok"`` otherwise.

    The rotations are ``cv2.stereoRectify``'s; the rectified images' intrinsics and size are
    not (``_framing``): OpenCV frames both on a common principal point, which for a baseline
    with a component along the optical axis (between two strips of oblique photos, or photos
    at two heights of an orbit) lies far outside the photo and, at ``alpha`` 0, zooms the
    rectified images 3-4x onto a small part of the photos."""
    k = intr.matrix()
    size = (intr.width_px, intr.height_px)
    r1, t1 = m1[:, :3], m1[:, 3]
    r2, t2 = m2[:, :3], m2[:, 3]
    rel_r = r2 @ r1.T
    rel_t = t2 - rel_r @ t1
    no_dist = np.zeros(5)
    rr1, rr2, _p1, _p2, _q, _, _ = cv2.stereoRectify(k, no_dist, k, no_dist, size, rel_r,
                                                     rel_t.reshape(3, 1),
                                                     flags=cv2.CALIB_ZERO_DISPARITY, alpha=0)
    rr1 = np.asarray(rr1, dtype=np.float64)
    rr2 = np.asarray(rr2, dtype=np.float64)
    base_r = rr1 @ (-rel_r.T @ rel_t)  # camera 2's centre in the rectified camera-1 frame
    vertical = bool(abs(base_r[1]) > abs(base_r[0]))
    axis = 1 if vertical else 0
    framed = _framing(intr, rr1, rr2, axis, params.max_rect_area_ratio)
    if framed is None:
        return None, "unframeable"
    k1, k2, rsize = framed
    shift = np.zeros(3)
    shift[axis] = -base_r[axis]
    p1 = np.hstack([k1, np.zeros((3, 1))])
    p2 = np.hstack([k2, (k2 @ shift).reshape(3, 1)])
    pc1 = sparse_pts @ r1.T + t1
    xr = pc1[pc1[:, 2] > 0] @ rr1.T  # rectified camera-1 frame
    h1 = xr @ p1[:, :3].T + p1[:, 3]
    h2 = xr @ p2[:, :3].T + p2[:, 3]
    ok = (h1[:, 2] > 0) & (h2[:, 2] > 0)
    u1 = h1[ok, :2] / h1[ok, 2:]
    u2 = h2[ok, :2] / h2[ok, 2:]
    inside = np.ones(len(u1), dtype=bool)
    for u in (u1, u2):
        inside &= (u[:, 0] >= 0) & (u[:, 0] < rsize[0]) & (u[:, 1] >= 0) & (u[:, 1] < rsize[1])
    n_shared = int(inside.sum())
    if n_shared < params.min_shared_sparse_points:
        return None, "few_sparse"
    disp = u1[inside, axis] - u2[inside, axis]
    lo, hi = np.percentile(disp, _RANGE_PERCENTILES)
    margin = params.disparity_margin_px
    dmin = math.floor(lo) - margin
    ndisp = math.ceil((hi - lo + 2 * margin) / _SGM_STEP_PX) * _SGM_STEP_PX
    if ndisp > params.max_disparity_range_px:
        return None, "wide_range"
    return PairRect(rr1, rr2, p1, p2, vertical, dmin, ndisp, n_shared, rsize,
                    float(k1[axis, 2] - k2[axis, 2])), "ok"


def _shifted(b: np.ndarray, pad: int, shift: int) -> np.ndarray:
    """(h, w + pad): column c holds ``b``'s column c - pad - shift (0 outside ``b``)."""
    h, w = b.shape
    out = np.zeros((h, w + pad), dtype=b.dtype)
    lo = max(0, pad + shift)
    hi = min(w + pad, w + pad + shift)
    if hi > lo:
        out[:, lo:hi] = b[:, lo - pad - shift:hi - pad - shift]
    return out


def match_pair(img1: np.ndarray, img2: np.ndarray, rect: PairRect, intr: Intrinsics,
               params: DenseParams) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """SGM on the rectified pair (see the module docstring): ``rows``, ``cols`` (n,) int of
    the matched pixels of the (maybe transposed) rectified first image and their disparity
    ``d`` (n,) float64 px (first-image coordinate minus second-image coordinate along the
    search axis). A pixel is kept when SGM's left-right check passes, its block in the first
    image has texture (grey std >= ``min_texture_std``), and both it and its match lie in the
    part of the rectified images that the photos cover."""
    k = intr.matrix()
    size = rect.size_px
    no_dist = np.zeros(5)
    map1 = cv2.initUndistortRectifyMap(k, no_dist, rect.rr1, rect.p1, size, cv2.CV_32FC1)
    map2 = cv2.initUndistortRectifyMap(k, no_dist, rect.rr2, rect.p2, size, cv2.CV_32FC1)
    full = np.full_like(img1, 255)
    a = cv2.remap(img1, map1[0], map1[1], cv2.INTER_LINEAR, borderValue=0)
    b = cv2.remap(img2, map2[0], map2[1], cv2.INTER_LINEAR, borderValue=0)
    valid_a = np.asarray(cv2.remap(full, map1[0], map1[1], cv2.INTER_NEAREST, borderValue=0) > 0)
    valid_b = np.asarray(cv2.remap(full, map2[0], map2[1], cv2.INTER_NEAREST, borderValue=0) > 0)
    if rect.vertical:
        a, b = a.T.copy(), b.T.copy()
        valid_a, valid_b = valid_a.T.copy(), valid_b.T.copy()
    bs = params.block_size_px
    pad = rect.ndisp_px
    a_pad = _shifted(a, pad, 0)
    b_pad = _shifted(b, pad, rect.dmin_px)
    # the aggregation mode (DenseParams.sgm_mode): MODE_SGBM is single-pass (5 paths, all from
    # the rows above) and biases a sloped surface's disparity by ~0.5 px towards the rows above
    # (town 12+17: walls 11 cm in front, ground 7 cm below); MODE_HH (8 paths) removes it
    sgm = cv2.StereoSGBM.create(minDisparity=0, numDisparities=rect.ndisp_px, blockSize=bs,
                                P1=8 * bs * bs, P2=32 * bs * bs, disp12MaxDiff=1,
                                uniquenessRatio=params.uniqueness_ratio,
                                speckleWindowSize=100, speckleRange=2,
                                mode=_SGM_MODES[params.sgm_mode])
    d_raw = sgm.compute(a_pad, b_pad)[:, pad:]
    af = a.astype(np.float32)
    mean = cv2.blur(af, (bs, bs))
    std = np.sqrt(np.maximum(cv2.blur(af * af, (bs, bs)) - mean * mean, 0.0))
    good = (d_raw >= 0) & valid_a & (std >= params.min_texture_std)
    rows, cols = np.nonzero(good)
    d = d_raw[rows, cols].astype(np.float64) / _SGM_SUBPIXEL + rect.dmin_px
    col2 = np.rint(cols - d).astype(np.int64)
    w = a.shape[1]
    in_b = (col2 >= 0) & (col2 < w)
    in_b[in_b] = valid_b[rows[in_b], col2[in_b]]
    # a point in front of both cameras has disparity -p2[axis, 3] / z: that sign, and at least
    # min_disparity_px (smaller is beyond any depth the pair can measure: near-infinite points)
    front_sign = -math.copysign(1.0, rect.p2[1 if rect.vertical else 0, 3])
    keep = in_b & ((d - rect.offset_px) * front_sign >= params.min_disparity_px)
    # a cost minimum on the range's first or last disparity is the clamp, not a match
    keep &= (d > rect.dmin_px + 1) & (d < rect.dmin_px + rect.ndisp_px - 2)
    return rows[keep], cols[keep], d[keep]
