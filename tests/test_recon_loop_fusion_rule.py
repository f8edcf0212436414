"""The dense stage's best-precision selection before the voxel vote (daemon.reconstruct.dense,
pair_quality): a surface that three stereo pairs agree on, one of them 3x more precise than
the others, is dropped by the ratio rule alone (one pair left, the 2-pair vote fails) and kept
when the selection also keeps the most precise pairs of each cell; pairs ranked below those
still go where enough better pairs see the cell."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from daemon.reconstruct import (
    DenseParams,
    PairCloud,
    best_pairs_mask,
    fuse_voxels,
    select_precise,
)

_GSD_M = 0.1
_SURFACE_Z_M = 0.55  # voxel centres: the plane z = 0.55 inside the cell [0, 1)^3


def _grid(z_m: float) -> np.ndarray:
    xs, ys = np.meshgrid(np.arange(10) * 0.1 + 0.05, np.arange(10) * 0.1 + 0.05)
    return np.stack([xs.ravel(), ys.ravel(), np.full(xs.size, z_m)], axis=1)


def _clouds() -> list[PairCloud]:
    """Pair 0 on the surface, err 1 cm/px; pairs 1 and 2 2 cm above / below it, 3 cm/px (3x:
    beyond the ratio 2); pairs 3 and 4 agree on a wrong surface 30 cm above it, 10 cm/px."""
    layers = [(_SURFACE_Z_M, 0.01), (_SURFACE_Z_M + 0.02, 0.03), (_SURFACE_Z_M - 0.02, 0.03),
              (_SURFACE_Z_M + 0.3, 0.1), (_SURFACE_Z_M + 0.3, 0.1)]
    pose = np.hstack([np.eye(3), np.zeros((3, 1))])
    return [PairCloud(k, pose, _grid(z), np.full(100, e)) for k, (z, e) in enumerate(layers)]


def _scores(points: np.ndarray) -> tuple[float, float]:
    """(completeness of the surface's 100 samples at 2 GSD, largest error) of a fused cloud."""
    if len(points) == 0:
        return 0.0, 0.0
    d, _ = cKDTree(points).query(_grid(_SURFACE_Z_M))
    return float(np.mean(d <= 2 * _GSD_M)), float(np.abs(points[:, 2] - _SURFACE_Z_M).max())


def _fused(min_pairs: int) -> np.ndarray:
    params = DenseParams(precision_ratio=2.0, precision_cell_gsd=10.0, fuse_voxel_gsd=1.0,
                         min_pairs_per_voxel=2, precision_min_pairs=min_pairs)
    kept = select_precise(_clouds(), _GSD_M, params)
    pts, support = fuse_voxels(kept, params.fuse_voxel_gsd * _GSD_M, params)
    assert (support >= 2).all()
    return pts


def test_ratio_alone_drops_a_consistent_surface_the_best_pairs_keep() -> None:
    assert _scores(_fused(0)) == (0.0, 0.0)  # only pair 0 is within 2x of the best: no vote
    pts = _fused(3)
    assert len(pts) == 100  # one point per voxel of the surface, the mean of pairs 0-2
    comp, err_max = _scores(pts)
    assert comp == 1.0 and err_max < 1e-12
    # with two pairs kept the vote holds too, but the mean is pulled 1 cm up by pair 1
    pts2 = _fused(2)
    assert len(pts2) == 100
    np.testing.assert_allclose(pts2[:, 2], _SURFACE_Z_M + 0.01)
    # the wrong surface of pairs 3 and 4: kept only when they rank among the kept pairs
    assert _scores(_fused(5))[1] > 0.29


def test_best_pairs_rank_by_precision_then_pair_id_per_cell() -> None:
    pts = np.array([[0.5, 0.5, 0.5], [0.6, 0.5, 0.5], [0.5, 0.6, 0.5], [1.5, 0.5, 0.5],
                    [1.6, 0.5, 0.5]])
    err = np.array([0.3, 0.1, 0.2, 0.5, 0.5])
    pair = np.array([7, 3, 5, 3, 7])
    # cell 0: pair 3 (0.1), then 5 (0.2), then 7 (0.3); cell 1: a tie, the lower id first
    assert best_pairs_mask(pts, err, pair, 1.0, 1).tolist() == [False, True, False, True, False]
    assert best_pairs_mask(pts, err, pair, 1.0, 2).tolist() == [False, True, True, True, True]
    assert best_pairs_mask(pts, err, pair, 1.0, 3).all()
