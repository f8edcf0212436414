"""Surface samples: density, count, hidden faces, ground margin, outward normals, seeds."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from scene_helpers import BOX_A, BOX_B, box_scene, write_messy

from planner.params import GeoOrigin, SamplingParams, SceneLimits
from planner.scene import build_scene, load_scene, sample_surface

BOX = (((0.0, 0.0), (10.0, 10.0, 10.0)),)


def footprint_dist(xy: np.ndarray, half: float = 5.0) -> np.ndarray:
    """Horizontal distance from points to the 10 x 10 m box footprint at the origin."""
    gap = np.maximum(np.abs(xy) - half, 0.0)
    return np.linalg.norm(gap, axis=1)


def test_density_and_hidden_faces() -> None:
    scene = box_scene(20.0, BOX)
    s = sample_surface(scene, SamplingParams(density_per_m2=1.0, ground_margin_m=None))
    visible_area = 4 * 100 + 100 + (40 * 40 - 100)  # walls, roof, ground outside the box
    assert len(s) == pytest.approx(visible_area, rel=0.06)
    assert s.points.shape == s.normals.shape == (len(s), 3)
    assert np.allclose(np.linalg.norm(s.normals, axis=1), 1.0)
    # nothing on the bottom cap or on the ground under the box
    under = (np.abs(s.points[:, 0]) < 4.99) & (np.abs(s.points[:, 1]) < 4.99) & \
        (s.points[:, 2] < 0.01)
    assert not under.any()
    assert (s.normals[:, 2] > -0.5).all()
    g = s.is_ground
    assert np.allclose(s.points[g, 2], 0.0) and (s.normals[g, 2] > 0.99).all()
    assert np.array_equal(g, scene.ground_faces[s.face_index])


def test_normals_outward_on_box() -> None:
    s = sample_surface(box_scene(20.0, BOX), SamplingParams(density_per_m2=0.5))
    b = ~s.is_ground
    p, n = s.points[b], s.normals[b]
    roof = p[:, 2] > 9.99
    assert (n[roof, 2] > 0.99).all()
    wall = ~roof
    assert (np.einsum("ij,ij->i", n[wall, :2], p[wall, :2]) > 0).all()
    assert np.allclose(n[wall, 2], 0.0, atol=1e-9)


def test_ground_margin() -> None:
    scene = box_scene(30.0, BOX)
    s = sample_surface(scene, SamplingParams(density_per_m2=1.0, ground_margin_m=6.0))
    d = footprint_dist(s.points[s.is_ground, :2])
    assert d.max() <= 6.0 + 1e-6
    assert d.max() >= 4.5  # ground up to the margin is kept
    s_all = sample_surface(scene, SamplingParams(density_per_m2=1.0, ground_margin_m=None))
    assert footprint_dist(s_all.points[s_all.is_ground, :2]).max() > 20.0


def test_count_mode_and_seed() -> None:
    scene = box_scene(20.0, BOX)
    s = sample_surface(scene, SamplingParams(count=3000))
    assert len(s) == 3000
    again = sample_surface(scene, SamplingParams(count=3000))
    assert np.array_equal(s.points, again.points) and np.array_equal(s.normals, again.normals)
    other = sample_surface(scene, SamplingParams(count=3000, seed=9))
    assert not np.array_equal(s.points, other.points)


def test_school_default_density() -> None:
    s = sample_surface(build_scene("school"), SamplingParams())
    assert len(s) >= 20_000
    assert 0.2 < s.is_ground.mean() < 0.7


def test_messy_mesh_normals(tmp_path: Path) -> None:
    """Bad winding, an inverted body, duplicates: samples still have outward normals."""
    p = write_messy(tmp_path / "messy.obj", (0.0, 0.0, 0.0))
    scene = load_scene(p, GeoOrigin(), None, SceneLimits())
    s = sample_surface(scene, SamplingParams(density_per_m2=1.0))
    pts, n = s.points[~s.is_ground], s.normals[~s.is_ground]
    assert len(pts) > 500
    for (cx, cy), (w, d, h) in (BOX_A, BOX_B):
        mine = (np.abs(pts[:, 0] - cx) <= w / 2 + 1e-6) & (np.abs(pts[:, 1] - cy) <= d / 2 + 1e-6)
        q, m = pts[mine], n[mine]
        roof = q[:, 2] > h - 1e-6
        assert roof.any() and (m[roof, 2] > 0.99).all()
        wall = ~roof
        rel = q[wall, :2] - np.array([cx, cy])
        assert (np.einsum("ij,ij->i", m[wall, :2], rel) > 0).all()
    assert (s.normals[s.is_ground, 2] > 0.99).all()
