"""View attractors (``SearchParams.view_attractor_k``; planner.search.view_attractors):

- the extra neighbours are the at most k selected candidates nearest v_ext within r_neib that are
  usable, not closed, not the current node and not visited; a committed view within the visit
  radius of one visits it; a rollback (fewer views) or another ReconState starts over;
- the selection is the TSP baseline's (planner.baselines.tsp_select on the same scene and
  parameters picks the same views, in the same order) and leaves the planner's state as it was;
- the search's expansions are offered them (the hops tried include every extra one), and a
  mission planned with them on a box scene is valid and complete.
"""

from __future__ import annotations

import numpy as np
from scene_helpers import box_scene
from search_helpers import LATTICE_SPACING_M, lattice

import planner.mission.prep as mission_prep
from planner.arrays import FloatArray
from planner.baselines import tsp_select
from planner.mission import plan_mission
from planner.params import PlannerParams
from planner.scene import Scene
from planner.search import PathSearch, StartState, ViewAttractors
from planner.yardstick import check_plan

SPACING = LATTICE_SPACING_M


class _Views:
    """A stand-in ReconState: committed view positions only."""

    def __init__(self) -> None:
        self.pos: list[FloatArray] = []

    @property
    def n_views(self) -> int:
        return len(self.pos)

    def view(self, view_id: int) -> tuple[FloatArray, float, float]:
        return self.pos[view_id].copy(), 0.0, 0.0


def test_the_extra_neighbours_are_the_nearest_open_selected_views() -> None:
    cands = lattice()
    sel = np.arange(0, len(cands), 7)
    va = ViewAttractors(cands, np.concatenate([sel, sel[:5]]), 3, 9.0, 0.5 * SPACING)
    assert len(va.cand) == len(sel)  # duplicates dropped, order kept
    assert va.cand.tolist() == sel.tolist()
    usable = np.ones(len(cands), dtype=bool)
    views = _Views()
    v_ext = np.array([1.0, -3.0, 21.0])
    got = va.extra(v_ext, usable, set(), -1, views)
    d = np.linalg.norm(cands[sel] - v_ext, axis=1)
    near = sel[np.argsort(d, kind="stable")]
    assert got.tolist() == near[:3].tolist()
    assert np.all(np.linalg.norm(cands[got] - v_ext, axis=1) <= 9.0)
    # closed, unusable and the current node are skipped: the next nearest come instead
    usable[got[1]] = False
    again = va.extra(v_ext, usable, {int(got[0])}, int(got[2]), views)
    assert again.tolist() == near[3:6].tolist()
    usable[:] = True
    # a committed photo near a selected view (a refit moved it 1 m) visits it
    views.pos.append(cands[got[0]] + np.array([1.0, 0.0, 0.0]))
    visited = va.extra(v_ext, usable, set(), -1, views)
    assert int(got[0]) not in visited.tolist()
    assert visited.tolist() == near[1:4].tolist()
    assert va.n_open == len(sel) - 1
    assert not va.is_open(int(got[0])) and va.is_open(int(got[1]))
    assert not va.is_open(int(sel[0]) + 1)  # not a selected view
    # rolled back: open again; another state: from its own views
    views.pos.clear()
    assert va.extra(v_ext, usable, set(), -1, views).tolist() == near[:3].tolist()
    other = _Views()
    other.pos.append(cands[near[1]])
    assert int(near[1]) not in va.extra(v_ext, usable, set(), -1, other).tolist()
    # nothing selected within r_neib: nothing extra
    assert len(va.extra(np.array([200.0, 0.0, 20.0]), usable, set(), -1, views)) == 0
    assert len(ViewAttractors(cands, np.zeros(0, np.int64), 3, 9.0, 2.0)
               .extra(v_ext, usable, set(), -1, views)) == 0


def _params(k: int | None) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={
        "allocation": p.allocation.model_copy(update={"iterations": 30}),
        "search": p.search.model_copy(update={"view_attractor_k": k})})


def _scene() -> Scene:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def test_the_selection_is_tsps_and_leaves_the_planners_state_alone() -> None:
    scene, p = _scene(), _params(3)
    prep = mission_prep.prepare(scene, p)
    va = prep.search.attract
    assert va is not None and len(va.cand) > 0
    assert prep.recon.n_views == 0 and prep.recon.coverage_fraction() == 0.0
    assert mission_prep.prepare(scene, _params(None)).search.attract is None
    tsp = tsp_select(scene, p, p.recon.target_fraction)
    want = tsp.cands[[i for i, _ in tsp.views]]
    assert np.array_equal(prep.candidates[va.cand], want)
    assert np.all(prep.search.usable[va.cand])


def test_expansions_offer_them_and_a_mission_with_them_is_valid() -> None:
    scene, p = _scene(), _params(3)
    prep = mission_prep.prepare(scene, p)
    search = prep.search
    assert search.attract is not None
    offered: list[np.ndarray] = []
    tried: list[np.ndarray] = []
    extra, safe_moves = search.attract.extra, search._safe_moves

    def spy_extra(*a, **kw):  # type: ignore[no-untyped-def]
        out = extra(*a, **kw)
        offered.append(out)
        return out

    def spy_moves(pos, vel, targets, *a, **kw):  # type: ignore[no-untyped-def]
        tried.append(np.array(targets))
        return safe_moves(pos, vel, targets, *a, **kw)

    search.attract.extra = spy_extra  # type: ignore[method-assign]
    search._safe_moves = spy_moves  # type: ignore[method-assign]
    # at rest one hop (d_ext) west of a selected view, the task due east: v_ext is at the view
    pos = prep.candidates[search.attract.cand]
    a = pos[np.flatnonzero(pos[:, 0] >= -10.0)[np.argmin(pos[pos[:, 0] >= -10.0, 0])]]
    start = StartState(pos=a - np.array([search.d_ext, 0.0, 0.0]), vel=np.zeros(3),
                       acc=np.zeros(3), t_s=0.0)
    assert isinstance(search, PathSearch)
    search.search(start, a[:2] + np.array([35.0, 0.0]), [], [])
    assert any(len(o) for o in offered), "no expansion was offered a selected view"
    assert any(np.all(np.isclose(search.cands[o[:, None]], a), axis=-1).any() for o in offered)
    # every view offered is among the targets of a hop tried (the first try's, when it had
    # a safe hop)
    every = np.vstack(tried)
    for o in offered:
        for c in search.cands[o]:
            assert np.any(np.all(np.isclose(every, c), axis=1))
    launch = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
    plan = plan_mission(scene, p, 2, launch, 4)
    assert plan.completion is not None and plan.completion.complete, plan.completion
    assert check_plan(plan, p, prep.space.clearance_m, prep.space.error_bound_m) == []
    assert sum(len(v.captures) for v in plan.vehicles) > 0
