"""The dense stage searches each stereo pair from the pair's own minimum disparity
(daemon.reconstruct.stereo_match): a pair with a large, known disparity offset is matched over
the whole part of the first photo that the second one sees, at the right depth, on real files."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from daemon.reconstruct import DenseParams, Intrinsics, View, match_pair, rectify_pair, run_dense

_INTR = Intrinsics(width_px=200, height_px=120, focal_px=150.0)
_DEPTH_M = 10.0  # a fronto-parallel textured wall this far in front of both cameras
_OFFSET_PX = 120  # its disparity: focal * baseline / depth
_BASELINE_M = _OFFSET_PX * _DEPTH_M / _INTR.focal_px  # 8 m


def _photos() -> tuple[np.ndarray, np.ndarray]:
    """Two photos of the wall: the second is the first moved by the disparity."""
    rng = np.random.default_rng(15)
    noise = rng.uniform(0, 255, (_INTR.height_px, _INTR.width_px + _OFFSET_PX))
    blurred = cv2.GaussianBlur(noise.astype(np.float32), (0, 0), 1.2)
    tex = cv2.normalize(blurred, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return tex[:, : _INTR.width_px].copy(), tex[:, _OFFSET_PX:_OFFSET_PX + _INTR.width_px].copy()


def _poses() -> tuple[np.ndarray, np.ndarray]:
    """cam_from_world (3, 4) of camera 1 at the origin and camera 2 ``_BASELINE_M`` to its
    right, both looking along +z (the camera frame is the world frame)."""
    m1 = np.hstack([np.eye(3), np.zeros((3, 1))])
    m2 = np.hstack([np.eye(3), np.array([[-_BASELINE_M], [0.0], [0.0]])])
    return m1, m2


def _sparse_points() -> np.ndarray:
    """(n, 3) points of the wall seen by both cameras (as the sparse stage would give)."""
    k_inv = np.linalg.inv(_INTR.matrix())
    uu, vv = np.meshgrid(np.linspace(_OFFSET_PX + 5, _INTR.width_px - 5, 6),
                         np.linspace(5, _INTR.height_px - 5, 5))
    rays = (k_inv @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])).T
    return np.asarray(rays / rays[:, 2:] * _DEPTH_M)


def test_a_large_disparity_offset_is_searched_over_the_whole_overlap() -> None:
    a, b = _photos()
    m1, m2 = _poses()
    params = DenseParams()
    rect, why = rectify_pair(m1, m2, _INTR, _sparse_points(), params)
    assert rect is not None and why == "ok" and not rect.vertical
    assert rect.dmin_px <= _OFFSET_PX < rect.dmin_px + rect.ndisp_px
    _rows, cols, d = match_pair(a, b, rect, _INTR, params)
    overlap_px = _INTR.height_px * (_INTR.width_px - _OFFSET_PX)
    # OpenCV alone leaves the first dmin + ndisp columns unmatched: here 136 of the 200, i.e.
    # 80 % of the overlap at best; searched from dmin, only SGM's block border is lost
    assert len(d) >= 0.9 * overlap_px
    assert np.abs(np.median(d) - _OFFSET_PX) < 0.25
    assert np.mean(np.abs(d - _OFFSET_PX) < 1.0) > 0.98
    assert cols.min() >= rect.dmin_px  # every match lies inside the second photo


def test_offset_pair_fuses_onto_the_wall(tmp_path: Path) -> None:
    a, b = _photos()
    m1, m2 = _poses()
    cv2.imwrite(str(tmp_path / "a.png"), a)
    cv2.imwrite(str(tmp_path / "b.png"), b)
    views = [View("a", np.zeros(3), 0.0, 0.0), View("b", np.zeros(3), 0.0, 0.0)]
    # one pair only, so one pair per voxel; baseline / depth 0.8
    params = DenseParams(max_base_depth_ratio=1.0, min_pairs_per_voxel=1)
    gsd_m = _DEPTH_M / _INTR.focal_px
    out = run_dense(views, _INTR, tmp_path, {"a": m1, "b": m2}, np.array([[0, 1.0], [1.0, 0]]),
                    _sparse_points(), gsd_m, params)
    assert out.n_pairs == 1 and len(out.points) > 2000
    # depth error per pixel of disparity at this geometry: 10 m / 120 px = 8 cm
    z_err_m = np.abs(out.points[:, 2] - _DEPTH_M)
    assert np.percentile(z_err_m, 95) < 0.1
    assert out.points[:, 0].min() > -_DEPTH_M * 0.7  # left edge of the overlap, plus slack


#: a surface whose disparity changes down the image by this many px a row (a wall seen from
#: above: nearer at the top), about the slope town 12+17's walls have in the rectified photos
_SLOPE_PX_PER_ROW = 0.2


def _sloped_photos() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Two photos of a textured surface whose disparity is ``_OFFSET_PX`` at mid-height and
    changes by ``_SLOPE_PX_PER_ROW`` a row, and that true disparity per row, (height,) px."""
    rng = np.random.default_rng(15)
    noise = rng.uniform(0, 255, (_INTR.height_px, _INTR.width_px + _OFFSET_PX + 40))
    tex = cv2.normalize(cv2.GaussianBlur(noise.astype(np.float32), (0, 0), 1.2), None, 0, 255,
                        cv2.NORM_MINMAX)
    rows = np.arange(_INTR.height_px, dtype=np.float32)
    d_true = _OFFSET_PX + _SLOPE_PX_PER_ROW * (rows - _INTR.height_px / 2)
    map_x = np.arange(_INTR.width_px, dtype=np.float32)[None, :] + d_true[:, None]
    map_y = np.repeat(rows[:, None], _INTR.width_px, axis=1)
    b = cv2.remap(tex, map_x.astype(np.float32), map_y, cv2.INTER_CUBIC)
    return (tex[:, :_INTR.width_px].astype(np.uint8), np.clip(b, 0, 255).astype(np.uint8),
            d_true.astype(np.float64))


def test_the_default_sgm_mode_is_unbiased_on_a_sloped_surface() -> None:
    """DenseParams.sgm_mode: OpenCV's single-pass MODE_SGBM lags towards the rows above on a
    surface whose depth changes down the image (h-prov15: town 12+17's walls 11-14 cm in front
    of the truth); the default eight-path MODE_HH does not."""
    a, b, d_true = _sloped_photos()
    m1, m2 = _poses()
    median_err = {}
    for mode in ("sgbm", "hh"):
        params = DenseParams(sgm_mode=mode)
        rect, why = rectify_pair(m1, m2, _INTR, _sparse_points(), params)
        assert rect is not None and why == "ok"
        rows, _cols, d = match_pair(a, b, rect, _INTR, params)
        assert len(d) > 8000
        median_err[mode] = float(np.median(d - d_true[rows]))
    assert DenseParams().sgm_mode == "hh"
    assert abs(median_err["hh"]) < 0.05  # px
    assert median_err["sgbm"] < -0.1  # the single-pass mode's lag (-0.2 px here)
