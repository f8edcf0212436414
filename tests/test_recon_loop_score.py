"""Scoring (daemon.reconstruct.score) against point sets whose numbers are known."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from scene_helpers import box_scene

from daemon.reconstruct import (
    GROUND,
    ScoreParams,
    SurfaceDistance,
    building_ids,
    evaluate,
    thresholds_m,
)
from planner.params import SamplingParams
from planner.scene import sample_surface

TWO_BOXES = (((-15.0, 0.0), (8.0, 8.0, 10.0)), ((15.0, 0.0), (8.0, 8.0, 6.0)))


def test_building_ids_are_connected_components() -> None:
    scene = box_scene(30.0, TWO_BOXES)
    ids = building_ids(scene)
    assert set(np.unique(ids)) == {GROUND, 0, 1}
    assert (ids[scene.ground_faces] == GROUND).all()
    assert (ids == 0).sum() == 12 and (ids == 1).sum() == 12


def test_surface_distance_is_exact_against_trimesh() -> None:
    scene = box_scene(30.0, TWO_BOXES)
    rng = np.random.default_rng(3)
    pts = rng.uniform([-30, -30, -2], [30, 30, 14], size=(3000, 3))
    d, _ = SurfaceDistance(scene.mesh).query(pts)
    _, ref, _ = trimesh.proximity.closest_point(scene.mesh, pts)
    np.testing.assert_allclose(d, ref, atol=1e-9)


def test_error_percentiles_and_completeness_of_a_known_perturbed_set() -> None:
    """Box 0's own truth samples moved outward by known distances; box 1 left out."""
    scene = box_scene(30.0, TWO_BOXES)
    params = ScoreParams()
    gsd_m = 0.001  # thresholds 2 / 5 / 7.5 mm: far below the 0.5 m sample spacing
    thr = thresholds_m(params, gsd_m)
    s = sample_surface(scene, SamplingParams(density_per_m2=params.samples_per_m2,
                                             seed=params.sample_seed,
                                             ground_margin_m=params.ground_margin_m))
    ids = building_ids(scene)
    on0 = np.flatnonzero(ids[s.face_index] == 0)
    # distances: a quarter each at 1, 4, 6 and 20 mm, outward along the face normal (convex
    # box: the distance to the surface is the offset; points low on walls are above the offset)
    levels = np.array([0.001, 0.004, 0.006, 0.020])
    off = levels[np.arange(on0.size) % 4]
    pts = s.points[on0] + s.normals[on0] * off[:, None]
    ev = evaluate(scene, pts, gsd_m, params)
    b0, b1 = ev.scores.buildings[0], ev.scores.buildings[1]
    assert b0["n_points"] == on0.size and b1["n_points"] == 0
    assert b0["error_90_m"] == pytest.approx(np.percentile(off, 90), abs=1e-9)
    assert b0["error_95_m"] == pytest.approx(np.percentile(off, 95), abs=1e-9)
    assert ev.scores.overall["error_95_m"] == pytest.approx(np.percentile(off, 95), abs=1e-9)
    # building 0's truth: its own faces' samples plus the ground within the margin of it
    mine = ev.truth.building == 0
    ground0 = ev.truth.points[mine & (ev.truth.points[:, 2] == 0.0)]
    assert b0["n_truth"] == mine.sum() == on0.size + len(ground0)
    assert len(ground0) > 0
    assert (np.abs(ground0[:, 0] + 15.0) <= 4.0 + params.ground_margin_m).all()
    assert (np.abs(ground0[:, 1]) <= 4.0 + params.ground_margin_m).all()
    for t in thr:
        assert b0[f"completeness_{t:.3f}"] == pytest.approx((off <= t).sum() / mine.sum())
        assert b1[f"completeness_{t:.3f}"] == 0.0
    n_truth = len(s.points)
    assert ev.scores.overall["n_truth"] == n_truth
    assert ev.scores.overall[f"completeness_{thr[0]:.3f}"] == pytest.approx(
        (off <= thr[0]).sum() / n_truth)
    assert np.isnan(b1["error_95_m"])


def test_empty_cloud_scores_zero_completeness() -> None:
    scene = box_scene(20.0)
    ev = evaluate(scene, np.zeros((0, 3)), 0.05)
    assert ev.scores.overall["n_points"] == 0
    assert all(ev.scores.overall[f"completeness_{t:.3f}"] == 0.0 for t in ev.scores.thresholds_m)
