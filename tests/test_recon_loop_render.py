"""Rendering (daemon.reconstruct.render): determinism, exact occlusion, the solid texture."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import trimesh
from recon_loop_helpers import look_at
from scene_helpers import box_scene

from daemon.reconstruct import NoiseTexture, Renderer, View, intrinsics_for, pixel_rays
from planner.params import CameraParams

SCALE = 0.03  # 164 x 109 px


def test_render_is_deterministic_and_textured() -> None:
    scene = box_scene()
    intr = intrinsics_for(CameraParams(), SCALE)
    v = look_at("a", (0.0, -25.0, 18.0), (0.0, 0.0, 5.0))
    a = Renderer(scene.mesh).render(v, intr)
    b = Renderer(scene.mesh).render(v, intr)
    assert a.image.shape == (intr.height_px, intr.width_px)
    assert np.array_equal(a.image, b.image) and np.array_equal(a.face, b.face)
    hit = a.face >= 0
    assert hit.any() and (~hit).any()  # the sky is in the picture
    assert a.image[hit].std() > 15.0  # enough texture for features


def test_first_hits_match_a_plain_reference_ray_caster() -> None:
    """Hit faces and depths equal trimesh's numpy ray/triangle engine (no embree)."""
    scene = box_scene(20.0, (((0.0, 0.0), (6.0, 6.0, 8.0)), ((0.0, 9.0), (4.0, 4.0, 14.0))))
    intr = intrinsics_for(CameraParams(), SCALE)
    v = look_at("a", (2.0, -22.0, 12.0), (0.0, 5.0, 4.0))
    r = Renderer(scene.mesh)
    img = r.render(v, intr)
    dirs = pixel_rays(v, intr)
    origins = np.broadcast_to(v.pos_enu, dirs.shape).copy()
    ref = trimesh.ray.ray_triangle.RayMeshIntersector(scene.mesh)
    locs, ray_idx, tri = ref.intersects_location(origins, dirs, multiple_hits=False)
    ref_face = np.full(len(dirs), -1)
    ref_face[ray_idx] = tri
    ref_t = np.full(len(dirs), np.nan)
    ref_t[ray_idx] = np.linalg.norm(locs - origins[ray_idx], axis=1)
    face = img.face.ravel()
    # a ray through a shared edge may report either face: compare the hit points instead
    assert ((face >= 0) == (ref_face >= 0)).mean() > 0.999
    both = (face >= 0) & (ref_face >= 0)
    fwd = v.rotation_cam_from_world()[2]
    z_ref = ref_t[both] * (dirs[both] @ fwd)
    np.testing.assert_allclose(img.depth_m.ravel()[both], z_ref, rtol=1e-4, atol=1e-3)
    # the tall box hides part of the ground and the low box behind it: occlusion is seen
    tall = set(range(len(scene.mesh.faces) - 12, len(scene.mesh.faces)))
    assert np.isin(face, list(tall)).any()


def test_nadir_depth_over_a_box_is_the_height_difference() -> None:
    scene = box_scene(20.0, (((0.0, 0.0), (10.0, 10.0, 10.0)),))
    intr = intrinsics_for(CameraParams(), SCALE)
    v = View("n", np.array([0.0, 0.0, 20.0]), 0.0, -math.pi / 2)
    img = Renderer(scene.mesh).render(v, intr)
    cy, cx = intr.height_px // 2, intr.width_px // 2
    assert abs(float(img.depth_m[cy, cx]) - 10.0) < 1e-3  # box top at 10 m
    assert abs(float(img.depth_m[2, 2]) - 20.0) < 1e-3  # ground at a corner


def test_texture_is_a_function_of_position_only() -> None:
    tex = NoiseTexture()
    rng = np.random.default_rng(0)
    pts = rng.uniform(-50, 50, size=(1000, 3))
    a = tex.albedo(pts, np.full(1000, 0.01))
    b = tex.albedo(pts[::-1].copy(), np.full(1000, 0.01))[::-1]
    assert np.array_equal(a, b)
    assert a.min() >= 0.0 and a.max() <= 1.0 and a.std() > 0.05
    # far views (large footprint) lose the fine octaves: smoother, never noisier
    far = tex.albedo(pts, np.full(1000, 1.0))
    assert not np.array_equal(a, far)


def test_render_views_reuses_photos_of_the_same_pose_and_settings(tmp_path: Path) -> None:
    from daemon.reconstruct import ReconstructParams, RenderParams, render_views

    scene = box_scene()
    intr = intrinsics_for(CameraParams(), SCALE)
    views = [look_at("a", (0.0, -25.0, 18.0), (0.0, 0.0, 5.0)),
             look_at("b", (5.0, -25.0, 18.0), (0.0, 0.0, 5.0))]
    params = ReconstructParams(render=RenderParams(scale=SCALE))
    first = render_views(scene, views, intr, tmp_path, params)
    png = tmp_path / "a.png"
    png.write_bytes(png.read_bytes())  # untouched content, new mtime
    stamp = png.stat().st_mtime_ns
    again = render_views(scene, views, intr, tmp_path, params)
    assert png.stat().st_mtime_ns == stamp  # kept, not rewritten
    for d1, d2 in zip(first, again, strict=True):
        np.testing.assert_array_equal(d1, d2)
    moved = [look_at("a", (1.0, -25.0, 18.0), (0.0, 0.0, 5.0)), views[1]]
    render_views(scene, moved, intr, tmp_path, params)
    assert png.stat().st_mtime_ns != stamp  # a new pose renders anew
