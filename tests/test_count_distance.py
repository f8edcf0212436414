"""The distance limit of what counts as coverage (ReconParams.count_max_distance_m, issue 15,
docs/benchmarks.md h-near15): the planner's visibility, its reachability, its h and the pruning's
own samples count a view only within the limit, while h's distance term w3 keeps the camera's
d_max; off (None) they keep the camera's d_max."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from recon_helpers import Samples, check_narrowed_visibility, ground
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.mission import (
    PruneSamples,
    build_recon,
    fresh_prune_samples,
    own_count_samples,
)
from planner.params import CameraParams, PlannerParams, ReconParams
from planner.recon import (
    Camera,
    Occlusion,
    ReconState,
    Visibility,
    counted_range_m,
    reachable_share,
)

LIMIT_M = 25.0


def _above(dist_m: float, tilt_deg: float = 0.0, azimuth_deg: float = 0.0) -> np.ndarray:
    """A camera position dist_m from (100, 100, 0), tilt_deg off the ground's normal."""
    a, b = math.radians(tilt_deg), math.radians(azimuth_deg)
    return np.array([100 + dist_m * math.sin(a) * math.cos(b),
                     100 + dist_m * math.sin(a) * math.sin(b), dist_m * math.cos(a)])


def _one_point() -> tuple[Any, Samples]:
    mesh = ground(200, 200)
    pts = np.array([[100, 100, 0]], float)
    return mesh, Samples(pts, np.array([[0, 0, 1.0]]), np.zeros(1, np.int64), np.ones(1, bool))


def _with_limit(p: PlannerParams, limit_m: float | None = LIMIT_M) -> PlannerParams:
    return p.model_copy(update={"recon": p.recon.model_copy(
        update={"count_max_distance_m": limit_m})})


def test_a_view_beyond_the_limit_does_not_count_and_one_within_does() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    assert cam.d_max_m > 40.0  # every distance below is within the camera's range
    off = Visibility(mesh, smp, cam)
    on = Visibility(mesh, smp, cam, max_distance_m=LIMIT_M)
    for dist, seen_on in ((20.0, [0]), (30.0, []), (40.0, [])):
        pos = _above(dist)
        assert off.candidates_visible(pos).tolist() == [0]  # the camera's d_max
        assert on.candidates_visible(pos).tolist() == seen_on
        assert on.reference_visible(pos).tolist() == seen_on


def test_counted_range_never_lengthens_the_cameras_and_checks_its_input() -> None:
    cam = Camera(CameraParams())
    assert counted_range_m(cam, None) == cam.d_max_m
    assert counted_range_m(cam, LIMIT_M) == LIMIT_M
    assert counted_range_m(cam, 10 * cam.d_max_m) == cam.d_max_m
    for bad in (0.0, -5.0):
        with pytest.raises(ValueError, match="max_distance_m"):
            counted_range_m(cam, bad)
    with pytest.raises(ValueError):
        ReconParams(count_max_distance_m=0.0)


def _h_of_three_views(vis: Visibility, smp: Samples, cam: Camera, dist_m: float) -> ReconState:
    st = ReconState(smp, cam, vis)
    for az in (0.0, 120.0, 240.0):  # three views at 20 deg tilt, looking at the point
        pos = _above(dist_m, 20.0, az)
        d = np.array([100.0, 100.0, 0.0]) - pos
        st.commit(pos, math.atan2(d[0], d[1]), math.atan2(d[2], math.hypot(d[0], d[1])))
    return st


def test_far_views_add_no_h_and_near_ones_keep_the_cameras_distance_term() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    for dist, counted in ((20.0, True), (32.0, False)):
        off = _h_of_three_views(Visibility(mesh, smp, cam), smp, cam, dist)
        on = _h_of_three_views(Visibility(mesh, smp, cam, max_distance_m=LIMIT_M), smp, cam,
                               dist)
        assert off.h[0] > 0 and off.n_observations[0] == 3
        if counted:  # w3 = 1 - d / d_max with the camera's d_max: the same h
            assert on.h[0] == off.h[0] and on.n_observations[0] == 3
        else:
            assert on.h[0] == 0 and on.n_observations[0] == 0


def test_build_recon_counts_within_the_limit_only_when_set() -> None:
    scene = box_scene()
    base = PlannerParams()
    _, cam, vis_off, rec_off = build_recon(scene, base)
    _, _, vis_on, rec_on = build_recon(scene, _with_limit(base))
    assert vis_off.d_max_m == cam.d_max_m
    assert vis_on.d_max_m == LIMIT_M
    assert rec_on.visibility is vis_on
    assert rec_on.d_max_m == rec_off.d_max_m == cam.d_max_m  # w3's d_max stays the camera's


def test_reachability_counts_within_the_limit() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    occ = Occlusion(mesh)
    far = np.array([_above(32.0, 20.0, az) for az in (0.0, 120.0, 240.0)])
    args = (smp.points, smp.normals, far, cam, occ, 2)
    assert reachable_share(*args)[0] == 1.0
    assert reachable_share(*args, None, LIMIT_M)[0] == 0.0
    assert reachable_share(*args, None, 35.0)[0] == 1.0


def test_the_pruning_samples_count_within_the_planners_limit() -> None:
    scene = box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))
    p = PlannerParams()
    p = _with_limit(p.model_copy(update={"search": p.search.model_copy(
        update={"prune_fresh_density_per_m2": 0.7, "prune_count_max_incidence_deg": 70.0})}))
    prep = mission_prep.prepare(scene, p)
    fresh = fresh_prune_samples(scene, p, prep.camera)
    assert prep.visibility.d_max_m == fresh.visibility.d_max_m == LIMIT_M
    planners = PruneSamples(prep.samples, prep.camera, prep.visibility, None)
    own = own_count_samples(scene, p, planners)  # its own incidence, the planner's range
    assert own.visibility is not prep.visibility and own.visibility.d_max_m == LIMIT_M


def test_fast_equals_reference_within_the_limit() -> None:
    check_narrowed_visibility(max_distance_m=LIMIT_M)
