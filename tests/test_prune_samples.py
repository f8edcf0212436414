"""The pruning on samples of its own (``search.prune_fresh_density_per_m2``; planner.mission.
prune_samples; issue 13 part 2, h-photo13).

- the pruning's own samples are a new draw: not the planner's, not the held-out yardstick's,
  about the density asked for, the same for the same parameters; a seed offset that would land
  on the held-out seed is refused;
- in a planned mission with the split pass on them (objective "coverage"), the kept photos hold
  the split target on the pruning's own samples (recomputed from scratch), the completion reads
  that share, only the pruning changed (the same trajectories and planned photos as without it),
  and the plan is valid.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.mission import (
    PruneSamples,
    fresh_prune_samples,
    fresh_seed,
    own_count_samples,
    plan_mission,
    prune_count_deg,
)
from planner.params import PlannerParams
from planner.recon import ReconState
from planner.yardstick import HoldoutParams, check_plan, holdout_samples

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
DENSITY_PER_M2 = 0.7


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _params(**search: object) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={"allocation": p.allocation.model_copy(update={"iterations": 30}),
                                "search": p.search.model_copy(update=search)})


def test_the_pruning_samples_are_a_draw_of_their_own() -> None:
    scene = _scene()
    p = _params(prune_fresh_density_per_m2=DENSITY_PER_M2)
    prep = mission_prep.prepare(scene, p)
    on = fresh_prune_samples(scene, p, prep.camera)
    again = fresh_prune_samples(scene, p, prep.camera)
    pts, own = np.asarray(on.samples.points), np.asarray(prep.samples.points)
    np.testing.assert_array_equal(pts, np.asarray(again.samples.points))
    ratio = on.n_samples / own.shape[0]
    assert ratio == pytest.approx(DENSITY_PER_M2 / p.sampling.density_per_m2, rel=0.05)
    held = np.asarray(holdout_samples(scene).points)
    for other in (own, held):  # no point shared with the planner's or the yardstick's samples
        d = np.linalg.norm(pts[:, None, :] - other[None, :, :], axis=2).min(axis=1)
        assert np.all(d > 1e-9)
    assert on.visibility.n_samples == on.n_samples and on.labels is None


def test_the_pruning_samples_count_the_planners_incidence_limit() -> None:
    """With recon.count_max_incidence_deg the pruning's own samples count views within that
    incidence too (h-angle15 and h-photo13 meet here), as the planner's visibility does."""
    scene = _scene()
    p = _params(prune_fresh_density_per_m2=DENSITY_PER_M2)
    p = p.model_copy(update={"recon": p.recon.model_copy(
        update={"count_max_incidence_deg": 60.0})})
    prep = mission_prep.prepare(scene, p)
    on = fresh_prune_samples(scene, p, prep.camera)
    assert prep.visibility.cos_min == pytest.approx(math.cos(math.radians(60.0)))
    assert on.visibility.cos_min == prep.visibility.cos_min


def test_an_offset_onto_the_held_out_seed_is_refused() -> None:
    p = _params(prune_fresh_density_per_m2=DENSITY_PER_M2)
    bad = p.model_copy(update={"sampling": p.sampling.model_copy(
        update={"seed": HoldoutParams().seed - p.search.prune_fresh_seed_offset})})
    assert fresh_seed(p) == p.sampling.seed + p.search.prune_fresh_seed_offset
    with pytest.raises(ValueError, match="held-out"):
        fresh_seed(bad)
    with pytest.raises(ValueError, match="held-out"):
        plan_mission(_scene(), bad, 2, LAUNCH, 4)


def test_a_mission_pruned_on_its_own_samples_holds_the_target_on_them() -> None:
    target = 0.6
    split = {"prune_split_pass": True, "prune_split_target": target,
             "prune_split_objective": "coverage"}
    base, fresh = _params(**split), _params(**split, prune_fresh_density_per_m2=DENSITY_PER_M2)
    plan_b, plan_f = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (base, fresh))
    for a, b in zip(plan_b.vehicles, plan_f.vehicles, strict=True):  # only the pruning differs
        assert a.trajectory.duration_s == b.trajectory.duration_s
    mb, mf = plan_b.metrics, plan_f.metrics
    assert mb["capture_pruning"]["n_before"] == mf["capture_pruning"]["n_before"]
    split_rep = mf["capture_pruning_split"]
    prep = mission_prep.prepare(_scene(), fresh)
    on = fresh_prune_samples(_scene(), fresh, prep.camera)
    rs = ReconState(on.samples, on.camera, on.visibility, fresh.recon)
    for v in plan_f.vehicles:
        for c in v.captures:
            rs.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    share = float(np.mean(rs.h_prime >= fresh.recon.good_h))
    assert share == pytest.approx(split_rep["coverage_after"], abs=1e-9)
    before = split_rep["coverage_before"]
    assert share >= min(before, math.ceil(target * on.n_samples) / on.n_samples) - 1e-9
    assert split_rep["n_after"] < split_rep["n_before"]  # room above 0.6: it pruned
    c = plan_f.completion
    assert c is not None and c.target == target and c.coverage == pytest.approx(share)
    assert c.complete
    assert mb["capture_pruning_split"]["coverage_after"] != split_rep["coverage_after"]
    assert check_plan(plan_f, fresh, prep.space.clearance_m, prep.space.error_bound_m) == []


def _limited(p: PlannerParams, deg: float = 60.0) -> PlannerParams:
    return p.model_copy(update={"recon": p.recon.model_copy(
        update={"count_max_incidence_deg": deg})})


def test_the_pruning_count_limit_of_its_own_resolves_and_builds_its_visibility() -> None:
    """search.prune_count_max_incidence_deg (h-yard60): None counts as the planner's
    visibility does; 85 (the camera's) gives the pruning a visibility of its own on the
    planner's samples, and the fresh samples count it too."""
    scene = _scene()
    p = _limited(_params())
    assert prune_count_deg(p) == 60.0 and prune_count_deg(_params()) is None
    own = _limited(_params(prune_count_max_incidence_deg=85.0))
    assert prune_count_deg(own) == 85.0
    prep = mission_prep.prepare(scene, own)
    on = PruneSamples(prep.samples, prep.camera, prep.visibility, None)
    assert own_count_samples(scene, p, on) is on  # the planner's limit: nothing new
    mine = own_count_samples(scene, own, on)
    assert mine is not on and mine.samples is on.samples
    assert mine.visibility.cos_min == pytest.approx(prep.camera.cos_max_incidence)
    assert prep.visibility.cos_min == pytest.approx(0.5)
    fresh = own.model_copy(update={"search": own.search.model_copy(
        update={"prune_fresh_density_per_m2": DENSITY_PER_M2})})
    assert fresh_prune_samples(scene, fresh, prep.camera).visibility.cos_min == \
        pytest.approx(prep.camera.cos_max_incidence)


def test_a_mission_under_a_count_limit_pruned_on_the_cameras_count_holds_it() -> None:
    """Planned with the planner counting views within 60 deg and pruned counting the camera's
    85: the kept photos hold the split target on the planner's samples counted within 85 deg
    (recomputed from scratch), the completion reads that share, the search is the same."""
    target = 0.6
    split = {"prune_split_pass": True, "prune_split_target": target,
             "prune_split_objective": "coverage"}
    base = _limited(_params(**split))
    own = _limited(_params(**split, prune_count_max_incidence_deg=85.0))
    plan_b, plan_o = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (base, own))
    for a, b in zip(plan_b.vehicles, plan_o.vehicles, strict=True):  # only the pruning differs
        assert a.trajectory.duration_s == b.trajectory.duration_s
    mb, mo = plan_b.metrics, plan_o.metrics
    assert mb["capture_pruning"]["n_before"] == mo["capture_pruning"]["n_before"]
    rep = mo["capture_pruning_split"]
    prep = mission_prep.prepare(_scene(), own)
    vis85 = own_count_samples(_scene(), own, PruneSamples(prep.samples, prep.camera,
                                                          prep.visibility, None)).visibility
    rs = ReconState(prep.samples, prep.camera, vis85, own.recon)
    for v in plan_o.vehicles:
        for c in v.captures:
            rs.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    share = float(np.mean(rs.h_prime >= own.recon.good_h))
    assert share == pytest.approx(rep["coverage_after"], abs=1e-9)
    assert share >= min(rep["coverage_before"],
                        math.ceil(target * prep.n_samples) / prep.n_samples) - 1e-9
    # counted within 85 deg the same photos see more than within 60: the plan's own coverage
    # (the planner's count) is lower than the share the pruning held
    assert mo["coverage"] < share
    c = plan_o.completion
    assert c is not None and c.target == target and c.coverage == pytest.approx(share)
    assert mb["capture_pruning_split"]["coverage_after"] != rep["coverage_after"]
    assert check_plan(plan_o, own, prep.space.clearance_m, prep.space.error_bound_m) == []
