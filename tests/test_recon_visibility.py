"""Camera model and delta(s, v): hand cases, occlusion, fast (embree) == reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from recon_helpers import Samples, box, grid_samples, ground, scene, town_scene, wall_scene

from planner.params import CameraParams
from planner.recon import Camera, Visibility, segment_hits_triangles


def test_d_max_from_gsd_and_override() -> None:
    cam = Camera(CameraParams())
    # 0.012 m * 8.8 mm / (13.2 mm / 5472 px) = 43.776 m
    assert cam.d_max_m == pytest.approx(43.776, abs=1e-3)
    assert Camera(CameraParams(d_max_override_m=30.0)).d_max_m == 30.0


def test_direction_set() -> None:
    cam = Camera(CameraParams())
    yaw, pitch = cam.directions()
    assert yaw.shape == pitch.shape == (8 * 4,)
    assert set(np.round(np.degrees(pitch), 6)) == {-20.0, -45.0, -70.0, -90.0}
    assert np.all(pitch <= 0) and np.all(pitch >= -math.pi / 2)
    assert len({(round(a, 6), round(b, 6)) for a, b in zip(yaw, pitch, strict=True)}) == 32


def test_in_fov_hand_cases() -> None:
    cam = Camera(CameraParams())  # 73.7 x 53.1 deg: half angles 36.85 and 26.55 deg
    o = np.zeros(3)
    pts = np.array([[0, 10, 0], [7, 10, 0], [10, 10, 0], [0, 10, 4], [0, 10, 6], [0, -10, 0]])
    # yaw 0 = looking north, horizontal: east offsets use the wide axis
    assert cam.in_fov(o, 0.0, 0.0, pts).tolist() == [True, True, False, True, False, False]
    # yaw 90 deg = looking east
    assert cam.in_fov(o, math.pi / 2, 0.0, [[10, 0, 0], [0, 10, 0], [10, 7, 0]]).tolist() == [
        True, False, True]
    # nadir, yaw 0: image width along east, height along north
    nadir = cam.in_fov(o, 0.0, -math.pi / 2, [[0, 0, -10], [6, 0, -10], [0, 6, -10], [0, 0, 10]])
    assert nadir.tolist() == [True, True, False, False]
    # nadir, yaw 90: the rectangle turns with the heading
    nadir90 = cam.in_fov(o, math.pi / 2, -math.pi / 2, [[6, 0, -10], [0, 6, -10]])
    assert nadir90.tolist() == [False, True]
    # pitch -45 looking north: a point straight ahead-down is in, one straight down is out
    assert cam.in_fov(o, 0.0, -math.pi / 4, [[0, 10, -10], [0, 0.1, -10]]).tolist() == [
        True, False]


def test_in_fov_all_matches_in_fov() -> None:
    cam = Camera(CameraParams())
    rng = np.random.default_rng(1)
    pts = rng.uniform(-30, 30, (200, 3))
    pos = np.array([1.0, 2.0, 3.0])
    allm = cam.in_fov_all(pos, pts)
    yaw, pitch = cam.directions()
    for k in range(len(yaw)):
        assert np.array_equal(allm[k], cam.in_fov(pos, yaw[k], pitch[k], pts))


def test_moller_trumbore() -> None:
    tri = np.array([[[0, 0, 0], [1, 0, 0], [0, 1, 0]]], float)
    assert segment_hits_triangles(np.array([0.2, 0.2, 1]), np.array([0.2, 0.2, -1]), tri)
    assert not segment_hits_triangles(np.array([0.2, 0.2, 1]), np.array([0.2, 0.2, 0.5]), tri)
    assert not segment_hits_triangles(np.array([0.8, 0.8, 1]), np.array([0.8, 0.8, -1]), tri)


def test_occlusion_behind_wall() -> None:
    mesh = scene([ground(40, 40), box((10, 20, 0), (30, 21, 10))])
    pts = np.array([[20, 10, 0], [20, 30, 0], [20, 21, 5], [20, 20, 5], [0.5, 10, 0]], float)
    nrm = np.array([[0, 0, 1], [0, 0, 1], [0, 1, 0], [0, -1, 0], [0, 0, 1]], float)
    smp = Samples(pts, nrm, np.zeros(5, np.int64), np.zeros(5, bool))
    vis = Visibility(mesh, smp, Camera(CameraParams()))
    assert vis.backend == "embree"
    cam_pos = np.array([20.0, 35.0, 5.0])  # north of the wall, below its top
    got = vis.candidates_visible(cam_pos).tolist()
    # 0 is behind the wall; 1 in front; 2 is the north face (facing the camera); 3 the south
    # face (back face); 4 is beside the wall's end, with a clear line of sight
    assert got == [1, 2, 4]
    assert vis.reference_visible(cam_pos).tolist() == got
    # from high above, the point behind the wall is visible again
    assert 0 in vis.candidates_visible(np.array([20.0, 10.0, 30.0])).tolist()
    # too far: beyond d_max
    assert vis.candidates_visible(np.array([20.0, 35.0, 60.0])).tolist() == []


def test_incidence_limit() -> None:
    mesh = ground(200, 200)
    pts = np.array([[100, 100, 0]], float)
    smp = Samples(pts, np.array([[0, 0, 1.0]]), np.zeros(1, np.int64), np.ones(1, bool))
    vis = Visibility(mesh, smp, Camera(CameraParams()))
    # incidence 84 deg visible, 86 deg not (distance 40 m)
    for ang, expect in ((84.0, [0]), (86.0, [])):
        a = math.radians(ang)
        pos = np.array([100 + 40 * math.sin(a), 100, 40 * math.cos(a)])
        assert vis.candidates_visible(pos).tolist() == expect
        assert vis.reference_visible(pos).tolist() == expect


@pytest.mark.parametrize("which", ["wall", "town"])
def test_fast_equals_reference(which: str) -> None:
    if which == "wall":
        mesh, smp = wall_scene()
    else:
        mesh = town_scene(2, 30.0, seed=3)
        smp = grid_samples(mesh, 4.0, seed=1)
    cam = Camera(CameraParams())
    vis = Visibility(mesh, smp, cam)
    rng = np.random.default_rng(7)
    lo, hi = mesh.bounds
    top = np.array([hi[0], hi[1], hi[2] + 15])
    positions = rng.uniform(np.asarray(lo) + np.array([0, 0, 3]), top, (6, 3))
    # keep positions outside the boxes
    positions = positions[~mesh.contains(positions)]
    vis.precompute(positions)
    yaw, pitch = cam.directions()
    for i, pos in enumerate(positions):
        fast = vis.candidates_visible(pos)
        ref = vis.reference_visible(pos)
        assert np.array_equal(fast, ref), f"position {i}"
        # uncached path equals the precomputed table
        vis2 = Visibility(mesh, smp, cam)
        assert np.array_equal(vis2.candidates_visible(pos), fast)
        k = int(rng.integers(len(yaw)))
        assert np.array_equal(vis.visible(pos, yaw[k], pitch[k]),
                              vis.reference_visible(pos, yaw[k], pitch[k]))


def test_cache_is_bounded() -> None:
    mesh, smp = wall_scene()
    vis = Visibility(mesh, smp, Camera(CameraParams()), cache_size=4)
    for x in range(10):
        vis.candidates_visible(np.array([float(x), 35.0, 8.0]))
    assert len(vis._lru) == 4


def test_bad_shapes() -> None:
    mesh, smp = wall_scene()
    vis = Visibility(mesh, smp, Camera(CameraParams()))
    with pytest.raises(ValueError, match="pos_enu"):
        vis.candidates_visible(np.zeros(2))
    with pytest.raises(ValueError, match="candidates"):
        vis.precompute(np.zeros((3, 2)))


def test_fast_equals_reference_on_demo_scene() -> None:
    from planner.params import PlannerParams
    from planner.scene import build_scene, sample_surface

    params = PlannerParams()
    sc = build_scene("demo")
    smp = sample_surface(sc, params.sampling)
    cam = Camera(params.camera)
    vis = Visibility(sc.mesh, smp, cam)
    rng = np.random.default_rng(2)
    top = float(sc.bounds_m[1, 2])
    # above every roof, so outside the buildings; low enough to see facades and occlusion
    pick = np.column_stack([rng.uniform(-45, 45, 4), rng.uniform(-35, 35, 4),
                            rng.uniform(top + 2, top + 12, 4)])
    vis.precompute(pick)
    for pos in pick:
        fast = vis.candidates_visible(pos)
        assert fast.size > 0
        assert np.array_equal(fast, vis.reference_visible(pos))
