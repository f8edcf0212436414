"""Roof views (``SearchParams.roof_view_fraction``; planner.search.roof_views):

- a column's roof view height is the highest upward-facing sample within the half short side of
  a nadir footprint at the view distance, plus that distance, clipped to the candidates' top
  level; NaN where no upward-facing sample is near (facade samples do not count);
- the extra neighbours are the usable, not closed candidates nearest the point above v_ext at
  that height, within r_neib; none when v_ext is within a lattice spacing of it;
- a mission planned with roof views on a box scene is valid and complete.
"""

from __future__ import annotations

import math

import numpy as np
from scene_helpers import box_scene
from search_helpers import LATTICE_SPACING_M, lattice

import planner.mission.prep as mission_prep
from planner.mission import plan_mission
from planner.params import PlannerParams
from planner.search import RoofViews
from planner.yardstick import check_plan

SPACING = LATTICE_SPACING_M


def _roof_and_wall() -> tuple[np.ndarray, np.ndarray]:
    """A flat roof at z 10 over x, y in [-4, 4] (normals up) and a tall wall at x = 16 up to
    z 30 (normals along +x: not upward-facing)."""
    g = np.arange(-4.0, 4.01, 1.0)
    rx, ry = np.meshgrid(g, g)
    roof = np.column_stack([rx.ravel(), ry.ravel(), np.full(rx.size, 10.0)])
    wz = np.arange(0.0, 30.01, 1.0)
    wall = np.column_stack([np.full(wz.size, 16.0), np.zeros(wz.size), wz])
    pts = np.vstack([roof, wall])
    nrm = np.vstack([np.tile([0.0, 0.0, 1.0], (len(roof), 1)),
                     np.tile([1.0, 0.0, 0.0], (len(wall), 1))])
    return pts, nrm


def test_roof_view_heights_and_the_extra_neighbours() -> None:
    cands = lattice()
    pts, nrm = _roof_and_wall()
    d_view, tan_half_v = 20.0, 0.5  # footprint half short side 10 m
    rv = RoofViews(cands, pts, nrm, d_view, tan_half_v, 30.0, SPACING, 3, 5.0)
    # over the roof and within 10 m of it: 10 + 20 = 30 m
    assert rv.height_at(np.array([0.0, 0.0])) == 30.0
    assert rv.height_at(np.array([12.0, 0.0])) == 30.0  # 8 m from the roof's edge
    # beyond 10 m from every roof sample: nothing (the wall faces sideways)
    assert math.isnan(rv.height_at(np.array([20.0, 20.0])))
    assert math.isnan(rv.height_at(np.array([16.0, -20.0])))
    # a higher roof view distance is clipped to the top lattice level (40 m)
    high = RoofViews(cands, pts, nrm, 35.0, tan_half_v, 30.0, SPACING, 3, 5.0)
    assert high.height_at(np.array([0.0, 0.0])) == 40.0
    usable = np.ones(len(cands), dtype=bool)
    v_ext = np.array([1.0, 0.0, 12.0])
    got = rv.extra(v_ext, usable, set(), -1)
    assert len(got) == 3
    centre = np.array([1.0, 0.0, 30.0])
    d = np.linalg.norm(cands - centre, axis=1)
    assert set(got.tolist()) == set(np.argsort(d, kind="stable")[:3].tolist())
    assert np.all(d[got] <= 5.0)
    # closed or unusable candidates are not offered
    closed = {int(got[0])}
    usable[got[1]] = False
    again = rv.extra(v_ext, usable, closed, -1)
    assert int(got[0]) not in again and int(got[1]) not in again
    # v_ext already within a spacing of its roof view height: nothing extra
    assert len(rv.extra(np.array([1.0, 0.0, 27.0]), np.ones(len(cands), bool), set(), -1)) == 0
    # no roof near: nothing extra
    assert len(rv.extra(np.array([20.0, 20.0, 12.0]), np.ones(len(cands), bool), set(), -1)) == 0


def test_a_mission_with_roof_views_is_valid_and_complete() -> None:
    scene = box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))
    p = PlannerParams()
    p = p.model_copy(update={
        "allocation": p.allocation.model_copy(update={"iterations": 30}),
        "search": p.search.model_copy(update={"roof_view_fraction": 0.7})})
    launch = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
    prep = mission_prep.prepare(scene, p)
    assert prep.search.roof is not None
    assert np.isfinite(prep.search.roof.z_view).any()
    plan = plan_mission(scene, p, 2, launch, 4)
    assert plan.completion is not None and plan.completion.complete, plan.completion
    assert check_plan(plan, p, prep.space.clearance_m, prep.space.error_bound_m) == []
    assert sum(len(v.captures) for v in plan.vehicles) > 0
