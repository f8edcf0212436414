"""Built-in procedural scenes: determinism, sizes and heights, launch points."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import trimesh
from scene_helpers import body_labels
from shapely.geometry import MultiPoint

from planner.errors import SceneError
from planner.params import GeoOrigin, PlannerParams
from planner.scene import (
    MAX_LAUNCH_POINTS,
    SCENE_NAMES,
    SafeSpace,
    build_scene,
    default_launch_points,
)

SPEC = {  # name: (x size, y size, building count range, top range)
    "demo": (100.0, 80.0, (3, 5), (8.0, 25.0)),
    "school": (300.0, 250.0, (10, 14), (8.0, 40.0)),
    "town": (160.0, 160.0, (26, 34), (6.0, 20.0)),
}


@pytest.fixture(scope="module")
def scenes() -> dict[str, object]:
    return {name: build_scene(name) for name in SCENE_NAMES}


@pytest.fixture(scope="module")
def spaces(scenes: dict) -> dict[str, SafeSpace]:
    return {name: SafeSpace(scenes[name], PlannerParams()) for name in ("demo", "town")}


def bodies(scene) -> list[trimesh.Trimesh]:
    bm = scene.buildings_mesh
    labels = body_labels(bm)
    return [trimesh.Trimesh(bm.vertices, bm.faces[labels == k], process=False)
            for k in np.unique(labels)]


def test_deterministic_and_seeded() -> None:
    for name in SCENE_NAMES:
        a, b = build_scene(name), build_scene(name)
        assert a.sha256 == b.sha256
        assert np.array_equal(a.mesh.vertices, b.mesh.vertices)
        assert np.array_equal(a.mesh.faces, b.mesh.faces)
    assert build_scene("town", seed=5).sha256 != build_scene("town").sha256


def test_common_properties(scenes: dict) -> None:
    for name, s in scenes.items():
        assert s.name == name and s.source is None
        assert s.ground_z_m == 0.0
        assert s.origin == GeoOrigin()
        assert np.array_equal(s.offset_enu_m, np.zeros(3))
        assert len(s.mesh.faces) < 50_000
        assert s.bounds_m[0, 2] == pytest.approx(0.0)
        g = s.ground_faces
        assert g.sum() >= 100, "ground must be subdivided"
        assert np.allclose(s.mesh.triangles[g][:, :, 2], 0.0)
        assert (s.mesh.face_normals[g][:, 2] > 0.99).all()
        for body in bodies(s):  # closed, outward prisms
            assert body.is_watertight and body.volume > 0


@pytest.mark.parametrize("name", ["demo", "school", "town"])
def test_sizes_and_heights(scenes: dict, name: str) -> None:
    sx, sy, (n_lo, n_hi), (h_lo, h_hi) = SPEC[name]
    s = scenes[name]
    ext = s.bounds_m[1] - s.bounds_m[0]
    assert ext[0] == pytest.approx(sx, rel=0.1) and ext[1] == pytest.approx(sy, rel=0.1)
    parts = bodies(s)
    assert n_lo <= len(parts) <= n_hi
    tops = np.array([p.bounds[1, 2] for p in parts])
    assert tops.min() >= h_lo - 1e-6 and tops.max() <= h_hi + 1e-6
    assert tops.max() >= h_hi - 3.0  # the range is used


def test_school_varied_footprints(scenes: dict) -> None:
    parts = bodies(scenes["school"])
    fill = []  # footprint area / bounding-box area: L, U, T, ring shapes are well below 1
    for p in parts:
        xy = p.vertices[:, :2]
        hull = MultiPoint([tuple(v) for v in xy]).convex_hull
        roof = p.face_normals[:, 2] > 0.99
        fill.append(p.area_faces[roof].sum() / hull.area)
    fill_a = np.array(fill)
    assert (fill_a < 0.8).sum() >= 3, "L, U, T or ring footprints expected"
    tops = np.array([p.bounds[1, 2] for p in parts])
    assert tops.max() >= 38.0  # the tower
    ext = np.array([p.bounds[1, :2] - p.bounds[0, :2] for p in parts])
    long_low = (ext.max(axis=1) > 3 * ext.min(axis=1)) & (tops <= 10.0)
    assert long_low.any(), "a long low hall expected"


def test_town_pitched_and_dense(scenes: dict) -> None:
    parts = bodies(scenes["town"])
    for p in parts:
        nz = np.abs(p.face_normals[:, 2])
        assert ((nz > 0.2) & (nz < 0.98)).any(), "pitched roof expected"
    cxy = np.array([p.bounds.mean(axis=0)[:2] for p in parts])
    half = np.array([(p.bounds[1, :2] - p.bounds[0, :2]) / 2 for p in parts])
    nearest = np.full(len(parts), np.inf)  # street width to the nearest neighbour
    for i, j in itertools.combinations(range(len(parts)), 2):
        g = np.abs(cxy[i] - cxy[j]) - half[i] - half[j]
        if (g < 0).any():  # neighbours across a street in x or in y
            nearest[i] = min(nearest[i], g.max())
            nearest[j] = min(nearest[j], g.max())
    gaps_a = nearest[np.isfinite(nearest)]
    assert len(gaps_a) == len(parts)
    assert gaps_a.min() >= 5.5, "streets at least ~6 m wide"
    assert np.median(gaps_a) <= 12.0, "narrow streets"


def test_castle(scenes: dict) -> None:
    s = scenes["castle"]
    ext = s.bounds_m[1] - s.bounds_m[0]
    assert ext[0] == pytest.approx(200.0, rel=0.1) and ext[1] == pytest.approx(200.0, rel=0.1)
    parts = bodies(s)
    sizes = np.array([p.bounds[1, :2] - p.bounds[0, :2] for p in parts])
    tops = np.array([p.bounds[1, 2] for p in parts])
    centres = np.array([p.bounds.mean(axis=0)[:2] for p in parts])
    central = (np.linalg.norm(centres, axis=1) < 20) & (sizes.min(axis=1) > 10)
    assert central.sum() == 1 and tops[central][0] == pytest.approx(35.0, abs=3.0)  # the keep
    assert (sizes.max(axis=1) < 1.0).sum() >= 5, "thin structures expected"
    assert (sizes.min(axis=1) < 4.0).sum() >= 5, "curtain walls expected"
    footprint = sum(p.area_faces[p.face_normals[:, 2] < -0.99].sum() for p in parts)
    assert footprint < 0.2 * ext[0] * ext[1], "mostly open"


@pytest.mark.parametrize("name", SCENE_NAMES)
def test_launch_points(scenes: dict, spaces: dict, name: str) -> None:
    s = scenes[name]
    b = s.bounds_m
    all9 = s.default_launch_enu_m
    assert all9.shape == (MAX_LAUNCH_POINTS, 3)
    params = PlannerParams()
    for n in range(1, MAX_LAUNCH_POINTS + 1):
        pts = default_launch_points(name, n)
        assert pts.shape == (n, 3)
        assert np.array_equal(pts, all9[:n])
        assert np.allclose(pts[:, 2], s.ground_z_m)
        if n > 1:
            d = np.linalg.norm(pts[:, None, :2] - pts[None, :, :2], axis=2)
            assert d[np.triu_indices(n, 1)].min() >= 12.0
            assert d[np.triu_indices(n, 1)].min() >= 2 * params.safety.d_safe_m
    xy = all9[:, :2]
    assert ((xy >= b[0, :2]) & (xy <= b[1, :2])).all()
    edge = np.minimum(xy - b[0, :2], b[1, :2] - xy).min(axis=1)
    assert (edge <= 10.0).all(), "at the edge of the footprint"
    if name in spaces:  # outside buildings, free climb column up to 40 m
        sp = spaces[name]
        assert not sp.inside(all9 + np.array([0, 0, 0.5])).any()
        col = np.concatenate([all9 + np.array([0, 0, z]) for z in np.arange(6.0, 40.0, 1.0)])
        assert sp.is_safe(col, params.safety.d_clear_m).all()
    else:  # school, castle: horizontal distance to every building body
        bm = s.buildings_mesh
        v = bm.triangles.reshape(-1, 3)
        d2 = np.min(np.linalg.norm(v[None, :, :2] - xy[:, None, :], axis=2), axis=1)
        assert d2.min() >= 15.0


def test_errors() -> None:
    with pytest.raises(SceneError, match="demo, school, town, castle"):
        build_scene("nosuch")
    with pytest.raises(SceneError, match="demo, school, town, castle"):
        default_launch_points("nosuch", 3)
    for n in (0, 10):
        with pytest.raises(SceneError, match="1 to 9"):
            default_launch_points("demo", n)


def test_scene_properties(scenes: dict) -> None:
    params = PlannerParams()
    assert not scenes["demo"].is_large(params)
    assert scenes["school"].is_large(params)
    assert scenes["school"].footprint_area_m2 == pytest.approx(75000.0)
    bm = scenes["demo"].buildings_mesh
    assert len(bm.faces) == int((~scenes["demo"].ground_faces).sum())
    summ = scenes["demo"].summary()
    assert summ["faces"] == len(scenes["demo"].mesh.faces)
