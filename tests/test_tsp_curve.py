"""planner.baselines.tsp.tsp_plans_at: TSP's plans at several coverage targets from one greedy
selection are the plans ``tsp_plan`` makes at each target (bench/bench_photo_coverage.py reads a
curve of them)."""

from __future__ import annotations

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.baselines.tsp as tsp_module
from planner.baselines import tsp_plan, tsp_plans_at
from planner.params import PlannerParams

#: a hang guard, not a bound (three greedy selections on a small box scene)
pytestmark = pytest.mark.timeout(600)

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])


def _at(params: PlannerParams, target: float) -> PlannerParams:
    return params.model_copy(update={"recon": params.recon.model_copy(
        update={"target_fraction": target})})


def _captures(plan) -> list[list[tuple[float, ...]]]:
    return [[(c.t_s, *c.pos_enu.tolist(), c.yaw_rad, c.gimbal_pitch_rad) for c in v.captures]
            for v in plan.vehicles]


def test_each_curve_plan_is_the_plan_at_its_target():
    scene, params = box_scene(), PlannerParams()
    targets = [0.5, 0.8]
    plans = tsp_plans_at(scene, params, targets, 2, LAUNCH)
    assert len(plans) == 2
    for target, plan in zip(targets, plans, strict=True):
        alone = tsp_plan(scene, _at(params, target), 2, LAUNCH)
        assert _captures(plan) == _captures(alone)
        assert plan.metrics["n_views"] == alone.metrics["n_views"]
        assert plan.metrics["coverage"] >= target
        assert plan.metrics["tsp_stop"] == "coverage target"
        assert plan.planner_params().recon.target_fraction == target
    assert plans[0].metrics["n_views"] < plans[1].metrics["n_views"]


def test_the_view_cap_is_reported(monkeypatch):
    monkeypatch.setattr(tsp_module, "TSP_MAX_VIEWS", 20)
    plans = tsp_plans_at(box_scene(), PlannerParams(), [0.5, 0.8], 2, LAUNCH)
    low, high = (p.metrics for p in plans)
    assert low["tsp_stop"] == "coverage target" and low["n_views"] < 20
    assert high["tsp_stop"] == "view cap" and high["n_views"] == 20
    assert high["coverage"] < 0.8


@pytest.mark.parametrize("targets", [[], [0.0], [1.2]])
def test_targets_must_be_shares(targets):
    with pytest.raises(ValueError, match="shares"):
        tsp_plans_at(box_scene(), PlannerParams(), targets, 2, LAUNCH)
