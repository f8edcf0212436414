"""Safe space: fast clearance against the exact reference, inside tests, bounds."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from hypothesis import example, given, settings
from hypothesis import strategies as st
from scene_helpers import box, box_scene, ground

from planner.params import PlannerParams, SamplingParams
from planner.scene import SafeSpace, Scene, build_scene, solid_inside

PARAMS = PlannerParams()


@pytest.fixture(scope="module")
def demo_space() -> SafeSpace:
    return SafeSpace(build_scene("demo"), PARAMS)


@pytest.fixture(scope="module")
def box_space() -> SafeSpace:
    scene = box_scene(20.0, (((0.0, 0.0), (10.0, 10.0, 10.0)), ((12.0, 8.0), (4.0, 4.0, 16.0))))
    params = PlannerParams(sampling=SamplingParams(clearance_voxel_m=0.5))
    return SafeSpace(scene, params)


def random_in_grid(space: SafeSpace, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lo, hi = space.grid_bounds_m
    lo = lo.copy()
    lo[2] = space.ground_z_m  # not below the ground (the field is negative there anyway)
    return rng.uniform(lo, hi, size=(n, 3))


@pytest.mark.parametrize("which", ["demo_space", "box_space"])
def test_fast_vs_exact(which: str, request: pytest.FixtureRequest) -> None:
    space: SafeSpace = request.getfixturevalue(which)
    pts = random_in_grid(space, 400, seed=1)
    # also points close to the surface, where it matters
    near = np.asarray(space.mesh.sample(400, seed=2))
    rng = np.random.default_rng(3)
    near = near + rng.normal(0, 2.0, size=near.shape)
    near = near[near[:, 2] > space.ground_z_m]
    pts = np.concatenate([pts, near])
    fast = space.clearance_m(pts)
    exact = space.exact_clearance_m(pts)
    err = np.abs(fast - exact)
    assert err.max() <= space.error_bound_m, (err.max(), space.error_bound_m)
    assert err.mean() < 0.3 * space.error_bound_m
    # the documented guarantee callers rely on
    safe = space.is_safe(pts, PARAMS.safety.d_clear_m)
    assert (exact[safe] >= PARAMS.safety.d_clear_m).all()


def test_error_bound_formula(box_space: SafeSpace) -> None:
    h = box_space.voxel_m
    assert h == pytest.approx(0.5)
    assert box_space.error_bound_m == pytest.approx(h * np.sqrt(3) + 0.34 * h)


def test_shapes_and_outside_grid(demo_space: SafeSpace) -> None:
    assert demo_space.clearance_m(np.zeros(3)).shape == ()
    assert demo_space.clearance_m(np.zeros((4, 5, 3))).shape == (4, 5)
    with pytest.raises(ValueError, match="expected"):
        demo_space.clearance_m(np.zeros((3, 2)))
    far = np.array([[500.0, 0.0, 30.0], [0.0, 0.0, 300.0], [-400.0, 300.0, 5.0]])
    fast = demo_space.clearance_m(far)
    exact = demo_space.exact_clearance_m(far)
    assert (fast <= exact + 1e-9).all() and (fast > 0).all()  # a lower bound out there
    assert demo_space.clearance_m(np.array([1000.0, 0.0, -3.0])) == pytest.approx(-3.0)


def test_inside_and_sign(demo_space: SafeSpace) -> None:
    scene = demo_space.scene
    bm = scene.buildings_mesh
    labels = trimesh.graph.connected_component_labels(bm.face_adjacency,
                                                      node_count=len(bm.faces))
    centres, above = [], []
    for k in np.unique(labels):
        part = trimesh.Trimesh(bm.vertices, bm.faces[labels == k], process=False)
        c = part.center_mass
        centres.append(c)
        above.append([c[0], c[1], part.bounds[1, 2] + 1.0])
    cen = np.array(centres)
    assert demo_space.inside(cen).all()
    assert (demo_space.clearance_m(cen) <= 0).all()
    assert (demo_space.exact_clearance_m(cen) < 0).all()
    assert not demo_space.inside(np.array(above)).any()
    assert demo_space.inside(np.array([[0.0, -30.0, -0.5]]))[0]  # below the ground
    assert not demo_space.inside(np.array([[0.0, -30.0, 0.5]]))[0]
    on_ground = cen.copy()
    on_ground[:, 2] = 0.0  # exactly on the ground, under each building
    assert demo_space.inside(on_ground).all()
    assert not demo_space.inside(np.array([[0.0, -30.0, 0.0]]))[0]


def test_inside_overlapping_and_open_bodies() -> None:
    g = ground(20.0)
    a = box((0.0, 0.0), (10.0, 10.0, 10.0))
    b = box((6.0, 0.0), (10.0, 4.0, 14.0))  # overlaps a
    c = box((-12.0, -12.0), (6.0, 6.0, 8.0))
    c = trimesh.Trimesh(c.vertices, c.faces[c.face_normals[:, 2] > -0.5])  # no bottom
    mesh = trimesh.util.concatenate([g, a, b, c])
    pts = np.array([[4.0, 0.0, 5.0],  # in both a and b
                    [0.0, 0.0, 5.0],  # in a only
                    [10.0, 0.0, 12.0],  # in b only, above a
                    [-12.0, -12.0, 4.0],  # in the open-bottom box
                    [0.0, 0.0, 11.0],  # above a
                    [-12.0, -12.0, 9.0],  # above c
                    [15.0, 15.0, 1.0]])  # open air
    got = solid_inside(mesh, pts, 0.0)
    assert got.tolist() == [True, True, True, True, False, False, False]
    scene = Scene(name="overlap", mesh=mesh, ground_z_m=0.0)
    space = SafeSpace(scene, PlannerParams(sampling=SamplingParams(clearance_voxel_m=0.5)))
    assert (space.clearance_m(pts[:4]) < 0).all() and (space.clearance_m(pts[4:]) > 0).all()


def test_coarsened_when_too_many_voxels() -> None:
    scene = box_scene()
    params = PlannerParams(sampling=SamplingParams(clearance_voxel_m=0.2, field_max_voxels=50_000))
    space = SafeSpace(scene, params)
    assert space.voxel_m > 0.2
    assert int(np.prod(space.shape)) <= 50_000
    pts = random_in_grid(space, 100, seed=5)
    assert np.abs(space.clearance_m(pts) - space.exact_clearance_m(pts)).max() \
        <= space.error_bound_m


@settings(max_examples=40, deadline=None)
@given(st.floats(-25, 25), st.floats(-25, 25), st.floats(0.5, 40),
       st.floats(-3, 3), st.floats(-3, 3), st.floats(-3, 3))
@example(0.0, 24.0, 36.0, 0.0, 1.0, -1.0)  # across the grid top (found in a suite run)
def test_field_lipschitz(x: float, y: float, z: float, dx: float, dy: float, dz: float) -> None:
    """The fast field changes no faster than distance itself (plus twice the bound) while both
    points are on the same side of the grid's edge. Across the edge it may jump: outside the grid
    the value is only a lower bound (distance to the mesh's box or the ground, planner.scene.space),
    so there the outside point's value must not exceed its exact clearance."""
    space = _lipschitz_space()
    p = np.array([x, y, z])
    q = p + np.array([dx, dy, dz])
    fp, fq = space.clearance_m(np.stack([p, q]))
    lo, hi = space.grid_bounds_m
    p_in, q_in = (bool(np.all((v >= lo) & (v <= hi))) for v in (p, q))
    if p_in == q_in:
        assert abs(fp - fq) <= np.linalg.norm(q - p) + 2 * space.error_bound_m
    else:
        outside, f_out = (q, fq) if p_in else (p, fp)
        assert f_out <= float(space.exact_clearance_m(outside)) + 1e-6


_CACHE: dict[str, SafeSpace] = {}


def _lipschitz_space() -> SafeSpace:
    if "s" not in _CACHE:
        _CACHE["s"] = SafeSpace(box_scene(), PARAMS)
    return _CACHE["s"]
