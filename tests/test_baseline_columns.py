"""The baselines flown as a crew from a shared launch strip flies them (issue 13 part 1, "all
checked with the same validity check"): their legs keep out of the other vehicles' launch
columns, so a piece's wait at its start point keeps it apart from the others
(planner.baselines.paper.finish_plan, planner.baselines.tsp_route, planner.baselines.oblique).
Before, statue's TSP plans at 0.92 and 0.97 failed the validity check (two vehicles 4.90 m
apart at t = 7.7 s; a vehicle 2.00 m from another's launch column)."""

from __future__ import annotations

import numpy as np
import pytest

from planner.baselines import (
    ObliqueParams,
    baseline_separation_m,
    clear_line_z,
    tsp_plans_at,
    tsp_select,
)
from planner.params import PlannerParams
from planner.scene import build_scene
from planner.search import Keepout
from planner.yardstick import evaluate_plan

#: a hang guard, not a bound (one greedy selection on the statue scene)
pytestmark = pytest.mark.timeout(600)


def test_statue_tsp_plans_are_valid_with_todays_views():
    scene, params = build_scene("statue"), PlannerParams()
    targets = [0.92, 0.97]
    sel = tsp_select(scene, params, max(targets))
    plans = tsp_plans_at(scene, params, targets, 3, selection=sel)
    sep = baseline_separation_m(params)
    for target, plan in zip(targets, plans, strict=True):
        m = evaluate_plan(plan)  # recomputed from the plan alone
        assert m["valid"], (target, m["reasons"])
        assert m["min_separation_m"] >= sep - 1e-6  # the waits at the start points hold
        assert m["min_column_distance_m"] >= params.safety.d_safe_m
        # the same views as the selection's (no view added, dropped or moved)
        n_t = next(j + 1 for j, c in enumerate(sel.cov_after) if c >= target)
        want = sorted(tuple(np.round(sel.cands[i], 6)) for i, _ in sel.views[:n_t])
        got = sorted(tuple(np.round(c.pos_enu, 6)) for v in plan.vehicles for c in v.captures)
        assert got == want
        assert m["coverage"] == pytest.approx(sel.cov_after[n_t - 1], abs=1e-9)


def test_an_oblique_line_is_raised_over_another_vehicles_launch_column():
    params = PlannerParams()
    op = ObliqueParams()
    far = 1e3  # no mesh nearby

    def clearance(pts):
        return np.full(len(pts), far)

    column = Keepout(np.array([0.0, 0.0]), -1.0, 16.0)
    z0 = 10.0
    over = clear_line_z(np.array([-30.0, 0, 0]), np.array([30.0, 0, 0]), z0, clearance, 0.0,
                        params, 0.0, op, [column])
    need = baseline_separation_m(params)
    assert 16.0 + need <= over <= 16.0 + need + 0.25 + op.raise_step_m
    beside = clear_line_z(np.array([-30.0, need + 1.0, 0]), np.array([30.0, need + 1.0, 0]),
                          z0, clearance, 0.0, params, 0.0, op, [column])
    assert beside == z0
    assert clear_line_z(np.array([-30.0, 0, 0]), np.array([30.0, 0, 0]), z0, clearance, 0.0,
                        params, 0.0, op) == z0  # no column: the line stays


def test_a_view_near_two_columns_goes_to_the_nearer_columns_vehicle():
    from planner.baselines import EDGE_PROBE_SPACING_M, Leg
    from planner.baselines.tsp import _to_column_owner

    params = PlannerParams()
    sep = baseline_separation_m(params)
    spacing = 10.0  # launch points this far apart: a view can be within sep of both columns
    cols = [Keepout.launch_column(np.array([x, 0.0, 0.0]), np.array([x, 0.0, 12.0]))
            for x in (0.0, spacing)]

    def view(x):
        return Leg(np.array([[x, 0.0, 6.0], [x, 0.0, 6.0]]), 0.0, 0.0, [1.0])

    # (x of the view, the piece it is in) -> the piece that flies it
    cases = [(5.2, 0, 1),  # 5.2 m from its own column, 4.8 m from the other's: the other's
             (4.8, 1, 0),
             (5.0, 0, 0), (5.0, 1, 1),  # as near to both: it stays
             (2.0, 1, 0),  # within sep of the other's column only: moved there (as before)
             (-20.0, 1, 1)]  # clear of both: stays
    for x, i, want in cases:
        pieces: list[list[Leg]] = [[], []]
        pieces[i].append(view(x))
        out = _to_column_owner(pieces, cols, sep)
        assert [len(p) for p in out] == [int(want == 0), int(want == 1)], (x, i)
        flown = out[want][0].pts[-1]
        others = [float(c.distance(flown[None])[0]) for j, c in enumerate(cols) if j != want]
        if float(cols[want].distance(flown[None])[0]) < sep + EDGE_PROBE_SPACING_M / 2:
            # no other column nearer than the flying vehicle's own: at least half the spacing
            assert min(others) >= spacing / 2 - 1e-9
