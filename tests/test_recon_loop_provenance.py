"""The dense stage's per-point provenance (daemon.reconstruct.dense: ``DenseResult.pair_index``,
``fuse_voxels_with_pairs``): each fused point's main pair is the pair with the most points in
its voxel (ties to the earlier pair), and reading it changes no point or support."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from test_recon_loop_disparity import _DEPTH_M, _INTR, _photos, _poses, _sparse_points

from daemon.reconstruct import (
    DenseParams,
    PairCloud,
    View,
    fuse_voxels,
    fuse_voxels_with_pairs,
    run_dense,
)

_POSE = np.hstack([np.eye(3), np.zeros((3, 1))])
_VOXEL_M = 1.0


def _cloud(pair: int, centres: list[tuple[float, float, float]], counts: list[int]) -> PairCloud:
    """``counts[k]`` points near voxel centre ``centres[k]`` (voxels of 1 m)."""
    pts = np.concatenate([np.array(c) + np.linspace(-0.2, 0.2, n)[:, None] * [1, 0, 0]
                          for c, n in zip(centres, counts, strict=True)])
    return PairCloud(0, _POSE, pts, np.ones(len(pts)), pair)


def test_the_main_pair_is_the_one_with_most_points_in_the_voxel() -> None:
    va, vb, vc = (0.5, 0.5, 0.5), (3.5, 0.5, 0.5), (6.5, 0.5, 0.5)
    # table indices need not follow the clouds' order: pairs 7 and 3
    clouds = [_cloud(7, [va, vb, vc], [3, 1, 2]), _cloud(3, [va, vb, vc], [1, 2, 2])]
    params = DenseParams(min_pairs_per_voxel=2)
    pts, sup, main = fuse_voxels_with_pairs(clouds, _VOXEL_M, params)
    by_x = {int(np.floor(p[0])): int(m) for p, m in zip(pts, main, strict=True)}
    assert by_x == {0: 7, 3: 3, 6: 7}  # 3 > 1; 2 > 1; tie 2 = 2 to the earlier cloud
    assert (sup == 2).all()
    # fusion with and without the provenance: the same points and support
    pts0, sup0 = fuse_voxels(clouds, _VOXEL_M, params)
    assert np.array_equal(pts0, pts) and np.array_equal(sup0, sup)


def test_provenance_follows_the_points_through_the_vote_and_the_cap() -> None:
    rng = np.random.default_rng(4)
    voxel_m = 0.25  # 24^3 voxels, 5 x 6000 points: more than max_points voxels pass the vote
    clouds = [PairCloud(0, _POSE, rng.uniform(0, 6, (6000, 3)), np.ones(6000), k)
              for k in range(5)]
    params = DenseParams(min_pairs_per_voxel=2, max_points=1000)
    pts, sup, main = fuse_voxels_with_pairs(clouds, voxel_m, params)
    pts0, sup0 = fuse_voxels(clouds, voxel_m, params)
    assert len(pts) == 1000 and np.array_equal(pts0, pts) and np.array_equal(sup0, sup)
    # brute force: per kept voxel, the cloud with the most points there, the first on ties
    for p, m in zip(pts, main, strict=True):
        key = np.floor(p / voxel_m)
        n = [int((np.floor(c.points / voxel_m) == key).all(axis=1).sum()) for c in clouds]
        assert m == int(np.argmax(n))


def test_run_dense_names_the_pair_that_made_each_point(tmp_path: Path) -> None:
    a, b = _photos()
    m1, m2 = _poses()
    cv2.imwrite(str(tmp_path / "a.png"), a)
    cv2.imwrite(str(tmp_path / "b.png"), b)
    # photo "c" has no pose (not registered): the pair table is built from "a" and "b" only
    views = [View("c", np.zeros(3), 0.0, 0.0), View("a", np.zeros(3), 0.0, 0.0),
             View("b", np.zeros(3), 0.0, 0.0)]
    ov = np.array([[0, 1.0, 1.0], [1.0, 0, 1.0], [1.0, 1.0, 0]])
    params = DenseParams(max_base_depth_ratio=1.0, min_pairs_per_voxel=1)
    out = run_dense(views, _INTR, tmp_path, {"a": m1, "b": m2}, ov, _sparse_points(),
                    _DEPTH_M / _INTR.focal_px, params)
    assert out.pairs == [("a", "b")] and len(out.points) > 2000
    assert out.pair_index.shape == (len(out.points),) and (out.pair_index == 0).all()
