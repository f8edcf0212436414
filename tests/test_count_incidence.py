"""The incidence limit of what counts as coverage (ReconParams.count_max_incidence_deg, issue 15,
docs/benchmarks.md h-angle15): the planner's visibility, its reachability and its h count a view
only within the limit; off (None) they keep the camera's 85 deg."""

from __future__ import annotations

import math

import numpy as np
import pytest
from recon_helpers import Samples, check_narrowed_visibility, ground
from scene_helpers import box_scene

from planner.mission import build_recon
from planner.params import CameraParams, PlannerParams, ReconParams
from planner.recon import (
    Camera,
    Occlusion,
    ReconState,
    Visibility,
    counted_cos_min,
    reachable_share,
)

LIMIT_DEG = 60.0
DIST_M = 30.0


def _at_incidence(deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """A camera position DIST_M from (100, 100, 0) seeing the ground's normal at deg."""
    a, b = math.radians(deg), math.radians(azimuth_deg)
    return np.array([100 + DIST_M * math.sin(a) * math.cos(b),
                     100 + DIST_M * math.sin(a) * math.sin(b), DIST_M * math.cos(a)])


def _one_point() -> tuple[object, Samples]:
    mesh = ground(200, 200)
    pts = np.array([[100, 100, 0]], float)
    return mesh, Samples(pts, np.array([[0, 0, 1.0]]), np.zeros(1, np.int64), np.ones(1, bool))


def test_the_limit_narrows_the_visibility_and_the_reference_agrees() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    off = Visibility(mesh, smp, cam)
    on = Visibility(mesh, smp, cam, max_incidence_deg=LIMIT_DEG)
    for deg, seen_on in ((55.0, [0]), (65.0, []), (80.0, [])):
        pos = _at_incidence(deg)
        assert off.candidates_visible(pos).tolist() == [0]  # the camera's 85 deg
        assert on.candidates_visible(pos).tolist() == seen_on
        assert on.reference_visible(pos).tolist() == seen_on


def test_counted_cos_min_never_widens_the_cameras_limit_and_checks_its_input() -> None:
    cam = Camera(CameraParams())
    assert counted_cos_min(cam, None) == cam.cos_max_incidence
    assert counted_cos_min(cam, LIMIT_DEG) == pytest.approx(0.5)
    assert counted_cos_min(cam, 90.0) == cam.cos_max_incidence
    for bad in (0.0, -5.0, 91.0):
        with pytest.raises(ValueError, match="max_incidence_deg"):
            counted_cos_min(cam, bad)
    with pytest.raises(ValueError):
        ReconParams(count_max_incidence_deg=0.0)


def test_grazing_views_add_no_reconstructability_under_the_limit() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    states = {lim: ReconState(smp, cam, Visibility(mesh, smp, cam, max_incidence_deg=lim))
              for lim in (None, LIMIT_DEG)}
    for st in states.values():
        for az in (0.0, 20.0, 40.0):  # three views at 70 deg, pairs 20-40 deg apart
            pos = _at_incidence(70.0, az)
            # look at the point: yaw from north, pitch down to it
            d = np.array([100.0, 100.0, 0.0]) - pos
            yaw = math.atan2(d[0], d[1])
            pitch = math.atan2(d[2], math.hypot(d[0], d[1]))
            st.commit(pos, yaw, pitch)
    assert states[None].h[0] > 0 and states[None].n_observations[0] == 3
    assert states[LIMIT_DEG].h[0] == 0 and states[LIMIT_DEG].n_observations[0] == 0


def test_build_recon_counts_with_the_limit_only_when_set() -> None:
    scene = box_scene()
    base = PlannerParams()
    on = base.model_copy(update={"recon": base.recon.model_copy(
        update={"count_max_incidence_deg": LIMIT_DEG})})
    _, cam, vis_off, _ = build_recon(scene, base)
    _, _, vis_on, rec_on = build_recon(scene, on)
    assert vis_off.cos_min == cam.cos_max_incidence
    assert vis_on.cos_min == pytest.approx(math.cos(math.radians(LIMIT_DEG)))
    assert rec_on.visibility is vis_on


def test_reachability_counts_with_the_limit() -> None:
    mesh, smp = _one_point()
    cam = Camera(CameraParams())
    occ = Occlusion(mesh)
    grazing = np.array([_at_incidence(70.0, az) for az in (0.0, 90.0, 180.0)])
    args = (smp.points, smp.normals, grazing, cam, occ, 2)
    assert reachable_share(*args)[0] == 1.0
    assert reachable_share(*args, counted_cos_min(cam, LIMIT_DEG))[0] == 0.0
    assert reachable_share(*args, counted_cos_min(cam, 75.0))[0] == 1.0


def test_fast_equals_reference_under_the_limit() -> None:
    check_narrowed_visibility(max_incidence_deg=LIMIT_DEG)
