"""A stereo pair whose baseline runs partly along the optical axis (the second photo taken
farther along the heading, both pitched down 45 deg: two strips of oblique photos, or two
heights of an orbit) is rectified onto the photos' whole footprints
(daemon.reconstruct.stereo_match): OpenCV's common principal point put these pairs' rectified
images 3-4x zoomed onto a small part of the photos, where too few sparse points fell for the
disparity range and the pair was skipped. Rendered photos of a box scene, real files."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np
from scene_helpers import box_scene

from daemon.reconstruct import (
    DenseParams,
    Renderer,
    RenderParams,
    SurfaceDistance,
    View,
    intrinsics_for,
    match_pair,
    rectify_pair,
    run_dense,
)
from planner.params import CameraParams

_SCALE = 0.08  # 438 x 292 px, as the bench
_PITCH_RAD = math.radians(-45.0)
_HEIGHT_M = 22.0
_STEP_M = 5.0  # second photo this far north of the first, both heading north


def _views() -> list[View]:
    return [View("a", np.array([0.0, -24.0, _HEIGHT_M]), 0.0, _PITCH_RAD),
            View("b", np.array([0.0, -24.0 + _STEP_M, _HEIGHT_M]), 0.0, _PITCH_RAD)]


def _pose(v: View) -> np.ndarray:
    return np.hstack([v.rotation_cam_from_world(), v.translation_cam_from_world()[:, None]])


def _sparse(depth_m: np.ndarray, v: View, intr_k: np.ndarray) -> np.ndarray:
    """(n, 3) surface points seen at a coarse grid of photo ``v``'s pixels (what the sparse
    stage gives: points on the surface the photo sees)."""
    h, w = depth_m.shape
    vv, uu = np.mgrid[4:h:16, 4:w:16]
    z = depth_m[vv, uu].ravel()
    ok = np.isfinite(z)
    rays = np.linalg.inv(intr_k) @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])
    cam = (rays * z)[:, ok]
    return np.asarray((v.rotation_cam_from_world().T @ cam).T + v.pos_enu)


def test_a_pair_with_a_baseline_along_the_view_is_framed_and_matched(tmp_path: Path) -> None:
    scene = box_scene()
    intr = intrinsics_for(CameraParams(), _SCALE)
    renderer = Renderer(scene.mesh, RenderParams(scale=_SCALE))
    va, vb = _views()
    ra, rb = renderer.render(va, intr), renderer.render(vb, intr)
    sparse = _sparse(ra.depth_m, va, intr.matrix())
    params = DenseParams()
    rect, why = rectify_pair(_pose(va), _pose(vb), intr, sparse, params)
    assert why == "ok" and rect is not None
    baseline_cam = va.rotation_cam_from_world() @ (vb.pos_enu - va.pos_enu)
    # the baseline is 45 deg off the optical axis; it is matched along rectified columns
    assert abs(abs(baseline_cam[2]) / np.linalg.norm(baseline_cam) - math.sqrt(0.5)) < 1e-6
    assert rect.vertical
    # most of photo a's sparse points are in both rectified images (before: under 12 of 400+)
    assert rect.n_shared >= 0.6 * len(sparse)
    # the rectified images are not zoomed: at least half the photos' focal length
    assert rect.p1[0, 0] >= 0.5 * intr.focal_px
    w, h = rect.size_px
    assert w * h <= params.max_rect_area_ratio * intr.width_px * intr.height_px + w + h
    _rows, _cols, d = match_pair(ra.image, rb.image, rect, intr, params)
    assert len(d) >= 0.3 * intr.width_px * intr.height_px
    for v, r in ((va, ra), (vb, rb)):
        cv2.imwrite(str(tmp_path / f"{v.name}.png"), r.image)
    gsd_m = intr.gsd_m(CameraParams().d_max_m)
    out = run_dense([va, vb], intr, tmp_path, {"a": _pose(va), "b": _pose(vb)},
                    np.array([[0.0, 0.8], [0.8, 0.0]]), sparse, gsd_m,
                    DenseParams(min_pairs_per_voxel=1))
    assert out.n_pairs == 1 and len(out.points) >= 2000
    dist_m, _ = SurfaceDistance(scene.mesh).query(out.points)
    # one pair, 5 m baseline at ~31 m: ~0.1 m of depth per pixel of disparity at the centre
    assert np.percentile(dist_m, 90) < 2 * gsd_m
