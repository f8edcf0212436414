"""Candidate viewpoints: clearance, outside buildings, flight volume, lattice spacing, geofence."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree

from planner.errors import SceneError
from planner.params import PlannerParams, SafetyParams
from planner.recon import (
    candidate_viewpoints,
    in_geofence,
    lattice_points,
    lattice_spacing_m,
    search_radii,
)
from planner.scene import SafeSpace, build_scene, flight_volume_m

PARAMS = PlannerParams()


@pytest.fixture(scope="module")
def demo() -> tuple:
    scene = build_scene("demo")
    space = SafeSpace(scene, PARAMS)
    return scene, space, candidate_viewpoints(scene, space, PARAMS)


@pytest.fixture(scope="module")
def town() -> tuple:
    scene = build_scene("town")
    space = SafeSpace(scene, PARAMS)
    return scene, space, candidate_viewpoints(scene, space, PARAMS)


def test_radii_and_spacing() -> None:
    demo, school = build_scene("demo"), build_scene("school")
    sp = PARAMS.search
    assert search_radii(demo, PARAMS) == (sp.d_ext_small_m, 5.0)
    # r_neib is the paper's (5 m small, 7 m large); d_ext is SearchParams.d_ext_*_m (paper 7 / 10,
    # our defaults 2 r_neib = 10 / 14, see docs/design-choices.md)
    assert search_radii(school, PARAMS) == (sp.d_ext_large_m, 7.0)
    paper = PARAMS.model_copy(update={"search": sp.model_copy(
        update={"d_ext_small_m": 7.0, "d_ext_large_m": 10.0})})
    assert search_radii(demo, paper) == (7.0, 5.0)
    assert search_radii(school, paper) == (10.0, 7.0)
    assert lattice_spacing_m(demo, PARAMS) == pytest.approx(4.0)
    assert lattice_spacing_m(school, PARAMS) == pytest.approx(5.6)


@pytest.mark.parametrize("which", ["demo", "town"])
def test_candidates_safe(which: str, request: pytest.FixtureRequest) -> None:
    scene, space, cands = request.getfixturevalue(which)
    assert cands.ndim == 2 and cands.shape[1] == 3 and len(cands) > 1000
    d_clear = PARAMS.safety.d_clear_m
    assert (space.clearance_m(cands) >= d_clear + space.error_bound_m).all()
    assert not space.inside(cands).any()
    rng = np.random.default_rng(0)
    pick = cands[rng.choice(len(cands), 150, replace=False)]
    assert (space.exact_clearance_m(pick) >= d_clear).all()
    vol = flight_volume_m(scene, PARAMS)
    assert (cands >= vol[0] - 1e-9).all() and (cands <= vol[1] + 1e-9).all()
    assert cands[:, 2].min() == pytest.approx(scene.ground_z_m + PARAMS.sampling.min_alt_m)
    # lattice: nearest neighbours one spacing apart, and a candidate near every free
    # lattice point's neighbourhood (the filter only removes unsafe points)
    step = lattice_spacing_m(scene, PARAMS)
    d, _ = cKDTree(cands).query(cands, k=2)
    assert np.allclose(np.median(d[:, 1]), step)
    lat = lattice_points(scene, PARAMS)
    removed = lat[~(cKDTree(cands).query(lat)[0] < 1e-9)]
    unsafe = (space.clearance_m(removed) < d_clear + space.error_bound_m) | \
        space.inside(removed)
    assert unsafe.all()


def test_a_ball_of_r_neib_holds_several(demo: tuple) -> None:
    scene, _, cands = demo
    _, r_neib = search_radii(scene, PARAMS)
    tree = cKDTree(cands)
    counts = np.array([len(x) for x in tree.query_ball_point(cands[::50], r_neib)])
    assert np.median(counts) >= 6


def test_geofence(demo: tuple) -> None:
    scene, space, cands = demo
    fence = np.array([[-40.0, -30.0], [40.0, -30.0], [0.0, 30.0]])
    fenced = candidate_viewpoints(scene, space, PARAMS, geofence_enu=fence)
    assert 0 < len(fenced) < len(cands)
    assert in_geofence(fenced, fence).all()
    # same set as filtering afterwards
    mine = cands[in_geofence(cands, fence)]
    assert len(mine) == len(fenced)
    assert in_geofence(np.array([[0.0, 0.0], [0.0, 40.0]]), fence[::-1]).tolist() == [True, False]
    for bad in (np.zeros((2, 2)), np.zeros((3, 3)), np.array([[0, 0], [1, np.nan], [0, 1.0]])):
        with pytest.raises(SceneError, match="geofence"):
            candidate_viewpoints(scene, space, PARAMS, geofence_enu=bad)


def test_larger_clearance_fewer(demo: tuple) -> None:
    scene, space, cands = demo
    params = PARAMS.model_copy(update={"safety": SafetyParams(d_clear_m=8.0)})
    fewer = candidate_viewpoints(scene, space, params)
    assert len(fewer) < len(cands)
    assert (space.clearance_m(fewer) >= 8.0 + space.error_bound_m).all()
