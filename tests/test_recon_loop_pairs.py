"""The dense stage's choice of stereo partners (daemon.reconstruct.dense.stereo_pairs): among the
partners inside the baseline / depth and view-angle bounds, the one whose baseline / depth is
nearest ``DenseParams.preferred_base_depth_ratio`` wins (equal overlap), and a partner outside
the bounds is never chosen. Nadir photos 20 m over a plane of sparse points, real
rectification (stereo_match.rectify_pair) of every candidate."""

from __future__ import annotations

import math

import numpy as np
import pytest

from daemon.reconstruct import DenseParams, View, intrinsics_for, stereo_pairs
from planner.params import CameraParams

_HEIGHT_M = 20.0
_OFFSETS_M = (0.0, 1.0, 3.0, 5.0, 8.0)  # baseline / depth 0.05, 0.15, 0.25, 0.4 to photo 0


def _setup() -> tuple[list[View], dict[str, np.ndarray], np.ndarray, np.ndarray]:
    views = [View(f"p{k}", np.array([x, 0.0, _HEIGHT_M]), 0.0, -math.pi / 2)
             for k, x in enumerate(_OFFSETS_M)]
    poses = {v.name: np.hstack([v.rotation_cam_from_world(),
                                v.translation_cam_from_world().reshape(3, 1)]) for v in views}
    xs, ys = np.meshgrid(np.linspace(-8.0, 16.0, 25), np.linspace(-8.0, 8.0, 17))
    sparse = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    overlap = np.full((len(views), len(views)), 0.5)
    np.fill_diagonal(overlap, 0.0)
    return views, poses, overlap, sparse


@pytest.mark.parametrize(("preferred", "partner"), [(0.05, 1), (0.15, 2), (0.25, 3), (1.0, 3)])
def test_partner_nearest_the_preferred_ratio_inside_the_bounds(preferred: float,
                                                               partner: int) -> None:
    views, poses, overlap, sparse = _setup()
    intr = intrinsics_for(CameraParams(), 0.08)
    params = DenseParams(pairs_per_image=1, preferred_base_depth_ratio=preferred)
    pairs = stereo_pairs(views, poses, overlap, sparse, intr, params)
    first = [j for i, j in pairs if i == 0]
    assert first == [partner]  # photo 4 (0.4) is beyond max_base_depth_ratio 0.35 even at 1.0
    assert all(abs(_OFFSETS_M[i] - _OFFSETS_M[j]) / _HEIGHT_M <= params.max_base_depth_ratio
               for i, j in pairs)
