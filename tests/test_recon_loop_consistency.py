"""The dense stage's per-point geometry and multi-view depth check (daemon.reconstruct
pair_quality, consistency): known angles come out, and a point that one stereo pair puts in
front of the surface the other pairs see is dropped while the surface is kept."""

from __future__ import annotations

import math

import numpy as np
from recon_loop_helpers import look_at

from daemon.reconstruct import (
    Intrinsics,
    PairCloud,
    View,
    best_precision_mask,
    depth_error_per_px_m,
    incidence_deg_image,
    keep_mask,
    triangulation_angle_deg,
    vote_counts,
)

_INTR = Intrinsics(width_px=120, height_px=90, focal_px=100.0)


def _pose(v: View) -> np.ndarray:
    return np.hstack([v.rotation_cam_from_world(), v.translation_cam_from_world()[:, None]])


def _ground_seen_by(v: View, step: int = 1) -> np.ndarray:
    """Points of the ground plane z = 0 under the pixels of ``v`` (every ``step`` px)."""
    k_inv = np.linalg.inv(_INTR.matrix())
    uu, vv = np.meshgrid(np.arange(0, _INTR.width_px, step), np.arange(0, _INTR.height_px, step))
    rays = (k_inv @ np.stack([uu.ravel(), vv.ravel(), np.ones(uu.size)])).T @ \
        v.rotation_cam_from_world()
    t = -v.pos_enu[2] / rays[:, 2]
    return np.asarray(v.pos_enu + rays[t > 0] * t[t > 0, None])


def test_triangulation_angle_and_incidence_of_known_geometry() -> None:
    # two cameras 10 m apart, the point 5 m in front of their midpoint: 2 atan(1) = 90 deg
    tri = triangulation_angle_deg(np.array([[0.0, 5.0, 0.0]]), np.array([-5.0, 0.0, 0.0]),
                                  np.array([5.0, 0.0, 0.0]))
    assert tri[0] == 90.0 or math.isclose(tri[0], 90.0, abs_tol=1e-9)
    # points of the plane z = 10 + x tan(a) on a grid, the camera at the origin: on its axis
    # the ray meets the plane at incidence a
    a = math.radians(35.0)
    xs, ys = np.meshgrid(np.linspace(-1, 1, 21), np.linspace(-1, 1, 21))
    img = np.stack([xs, ys, 10.0 + xs * math.tan(a)], axis=2)
    inc = incidence_deg_image(img, 2)
    assert math.isclose(inc[10, 10], 35.0, abs_tol=0.5)
    assert np.isnan(inc[0, 0])  # no neighbours two pixels out


def test_a_point_in_front_of_the_surface_the_others_see_is_dropped() -> None:
    views = [look_at(f"v{k}", (x, -20.0, 20.0), (x, 0.0, 0.0)) for k, x in
             enumerate((-3.0, 0.0, 3.0))]
    grounds = [_ground_seen_by(v) for v in views]
    clouds = [PairCloud(k, _pose(v), g, np.ones(len(g))) for k, (v, g) in
              enumerate(zip(views, grounds, strict=True))]
    floater = np.array([[0.0, 0.0, 4.0]])  # 4 m above the ground, seen by all three
    clouds[1] = PairCloud(1, clouds[1].cam_from_world, np.vstack([grounds[1], floater]),
                          np.ones(len(grounds[1]) + 1))
    votes = vote_counts(clouds, _INTR, rel_tol=0.01, abs_tol_m=0.05)
    agree, through = votes[1]
    keep = keep_mask(agree, through, min_agree=1)
    assert not keep[-1]  # the others see the ground behind it: a free-space violation
    assert through[-1] == 2 and agree[-1] == 0
    # the ground that two cameras see is kept (all of it that another camera sees too)
    assert keep[:-1].mean() > 0.5
    assert keep_mask(*votes[0], min_agree=1).mean() > 0.5
    # with no agreement asked and the see-through rule alone the floater still goes
    assert not keep_mask(agree, through, min_agree=0)[-1]


def test_imprecise_points_go_only_where_precise_ones_cover_the_same_cell() -> None:
    # a wall seen by a near pair (2 m baseline at 10 m) and a far one (2 m at 60 m); the far
    # pair alone sees the wall's right half
    near_c = (np.array([-1.0, -10.0, 0.0]), np.array([1.0, -10.0, 0.0]))
    far_c = (np.array([-1.0, -60.0, 0.0]), np.array([1.0, -60.0, 0.0]))
    xs, zs = np.meshgrid(np.arange(-4.0, 4.0, 0.1), np.arange(-1.0, 1.0, 0.1))
    wall = np.stack([xs.ravel(), np.zeros(xs.size), zs.ravel()], axis=1)
    near = wall[wall[:, 0] < 0.0]
    e_near = depth_error_per_px_m(near, *near_c, focal_px=300.0)
    e_far = depth_error_per_px_m(wall, *far_c, focal_px=300.0)
    # 10 m: 3.3 cm/px over an 11.4 deg angle; 60 m: 20 cm/px over 1.9 deg: 6 m per px
    at_mid = depth_error_per_px_m(np.zeros((1, 3)), *near_c, focal_px=300.0)[0]
    assert math.isclose(at_mid, math.sqrt(101.0) / 300.0 / math.sin(2 * math.atan(0.1)))
    assert e_far.min() > 20 * e_near.max()
    keep = best_precision_mask(np.vstack([near, wall]), np.concatenate([e_near, e_far]),
                               cell_m=1.0, ratio=2.0)
    k_near, k_far = keep[: len(near)], keep[len(near):]
    assert k_near.all()
    assert not k_far[wall[:, 0] < -0.5].any()  # the near pair covers these cells
    assert k_far[wall[:, 0] >= 0.0].all()  # only the far pair sees the right half
