"""Post-planning pruning of redundant photos (issue 13, part 2; planner.mission.prune_captures).

- On a box scene photographed from many random viewpoints, the pass removes photos and every
  point keeps h' >= min(h' before, keep_h) - slack, recomputed from scratch pair by pair
  (planner.recon.heuristic.reference_h, with no storage cap), the share of covered points stays
  at the target, and every remaining photo keeps its match partners;
- with slack 0 a point below the keep level loses nothing, and the pass is deterministic;
- in a planned mission the pass only removes photos (the trajectories are the same, every kept
  photo is one the planner took), and the plan stays complete;
- the coverage objective (``prune_objective`` "coverage"): for any set of photos and any
  coverage asked for (property test), the share of points at h' >= good_h, recomputed from
  scratch, stays >= min(asked, before), every remaining photo keeps its match partners, and
  on a random set it removes more photos than the per-sample floor; ``photos_at_coverage`` (the
  equal-coverage comparison) is that pass on a scene's planner samples;
- the split pass (``prune_objective`` "coverage_split"): the guard half is a fixed half of the
  samples, and after the pass it still holds min(target, its share before), recomputed from
  scratch, whatever the other half lost; the pass is deterministic.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import h_prime_from_scratch, overlap_partners, random_photos
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.io import Capture
from planner.mission import guard_half, keep_level_h, photos_at_coverage, plan_mission
from planner.mission.prune_captures import prune_captures
from planner.params import PlannerParams
from planner.yardstick import check_plan

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
N_VIEWS = 36


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _photos(prep: Any, seed: int) -> list[list[Capture]]:
    return random_photos(prep, seed, N_VIEWS)


def _h_prime(prep: Any, caps: list[Capture]) -> np.ndarray:
    return h_prime_from_scratch(prep, caps)


def _partners(prep: Any, caps: list[Capture], min_overlap: float) -> np.ndarray:
    return overlap_partners(prep, caps, min_overlap)


def test_pruning_keeps_every_point_and_every_photo_matchable() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    slack = 1.0
    sp = prep.params.search.model_copy(update={"prune_slack_h": slack})
    photos = _photos(prep, 7)
    flat = [c for v in photos for c in v]
    out, rep = prune_captures(photos, prep.camera, prep.visibility, prep.params.recon, sp)
    kept = [c for v in out for c in v]
    assert rep.n_before == N_VIEWS and rep.n_after == len(kept) < N_VIEWS
    assert rep.per_vehicle_after == [len(v) for v in out]
    ids = {id(c) for c in flat}
    assert all(id(c) in ids for c in kept)  # only removes, never changes a photo
    for v_in, v_out in zip(photos, out, strict=True):  # order kept within each vehicle
        assert [c.t_s for c in v_out] == sorted(c.t_s for c in v_out)
        assert {id(c) for c in v_out} <= {id(c) for c in v_in}
    before, after = _h_prime(prep, flat), _h_prime(prep, kept)
    keep = keep_level_h(sp, prep.params.recon)
    assert np.all(after >= np.minimum(before, keep) - slack - 1e-6)
    good, target = prep.params.recon.good_h, prep.params.recon.target_fraction
    assert np.mean(after >= good) >= min(np.mean(before >= good), target) - 1e-9
    assert rep.coverage_after == pytest.approx(np.mean(after >= good), abs=1e-9)
    p0 = _partners(prep, flat, sp.prune_min_overlap)
    p1 = _partners(prep, kept, sp.prune_min_overlap)
    kept_idx = [i for i, c in enumerate(flat) if id(c) in {id(k) for k in kept}]
    assert np.all(p1 >= np.minimum(p0[kept_idx], sp.prune_min_partners))
    again, rep2 = prune_captures(photos, prep.camera, prep.visibility, prep.params.recon, sp)
    assert [[id(c) for c in v] for v in again] == [[id(c) for c in v] for v in out]
    assert rep2 == rep


def test_a_larger_slack_removes_more_and_the_strict_pass_loses_nothing_below_the_keep_level(
        ) -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    photos = _photos(prep, 11)
    flat = [c for v in photos for c in v]
    n_after = []
    for slack in (0.0, 3.0):
        sp = prep.params.search.model_copy(update={"prune_slack_h": slack})
        out, rep = prune_captures(photos, prep.camera, prep.visibility, prep.params.recon, sp)
        n_after.append(rep.n_after)
        if slack == 0.0:
            before, after = _h_prime(prep, flat), _h_prime(prep, [c for v in out for c in v])
            low = before < keep_level_h(sp, prep.params.recon)
            assert np.all(after[low] >= before[low] - 1e-6)
    assert n_after[1] < n_after[0]


def _short_mission(**search: object) -> PlannerParams:
    """The defaults with a 30-iteration swarm (the planned-mission tests) and these search
    parameters."""
    p = PlannerParams()
    return p.model_copy(update={"allocation": p.allocation.model_copy(update={"iterations": 30}),
                                "search": p.search.model_copy(update=search)})


def test_a_planned_mission_only_loses_photos_and_stays_complete() -> None:
    p = _short_mission()
    off = p.model_copy(update={"search": p.search.model_copy(update={"prune_captures": False})})
    pruned, full = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (p, off))
    n_p = sum(len(v.captures) for v in pruned.vehicles)
    n_f = sum(len(v.captures) for v in full.vehicles)
    assert pruned.metrics["capture_pruning"]["n_before"] == n_f
    assert pruned.metrics["capture_pruning"]["n_after"] == n_p < n_f
    assert "capture_pruning" not in full.metrics
    for a, b in zip(pruned.vehicles, full.vehicles, strict=True):
        assert a.trajectory.duration_s == b.trajectory.duration_s
        times = {round(c.t_s, 9) for c in b.captures}
        assert all(round(c.t_s, 9) in times for c in a.captures)
    assert pruned.completion is not None and pruned.completion.complete, pruned.completion
    assert pruned.metrics["coverage"] >= p.recon.target_fraction


_PREP: dict[str, Any] = {}


def _prep() -> Any:
    """The box scene's preparation, built once (hypothesis runs the property many times)."""
    if "prep" not in _PREP:
        _PREP["prep"] = mission_prep.prepare(_scene(), PlannerParams())
    return _PREP["prep"]


def _covering_recon(prep: Any, h_before: np.ndarray) -> Any:
    """The recon parameters with good_h at the 40th percentile of h' before (36 random photos
    bring few points to 12): about 60 % of the points start covered, so the guard matters."""
    return prep.params.recon.model_copy(update={"good_h": float(np.quantile(h_before, 0.4))})


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**16), asked=st.floats(0.3, 1.0))
def test_the_coverage_objective_keeps_the_share_asked_for_and_every_photo_matchable(
        seed: int, asked: float) -> None:
    prep = _prep()
    sp = prep.params.search.model_copy(update={"prune_objective": "coverage",
                                               "prune_slack_h": 0.0})
    photos = _photos(prep, seed)
    flat = [c for v in photos for c in v]
    before = _h_prime(prep, flat)
    rp = _covering_recon(prep, before)
    out, rep = prune_captures(photos, prep.camera, prep.visibility, rp, sp, min_coverage=asked)
    kept = [c for v in out for c in v]
    ids = {id(c) for c in flat}
    assert all(id(c) in ids for c in kept) and rep.n_after == len(kept)
    after = _h_prime(prep, kept)
    share_before = float(np.mean(before >= rp.good_h))
    assert share_before > 0.5
    assert np.mean(after >= rp.good_h) >= min(share_before, asked) - 1e-9
    assert rep.coverage_after == pytest.approx(np.mean(after >= rp.good_h), abs=1e-9)
    p0 = _partners(prep, flat, sp.prune_min_overlap)
    p1 = _partners(prep, kept, sp.prune_min_overlap)
    kept_ids = {id(k) for k in kept}
    kept_idx = [i for i, c in enumerate(flat) if id(c) in kept_ids]
    assert np.all(p1 >= np.minimum(p0[kept_idx], sp.prune_min_partners))


def test_the_coverage_objective_removes_more_than_the_floor_and_equal_coverage_uses_it() -> None:
    prep = _prep()
    photos = _photos(prep, 7)
    flat = [c for v in photos for c in v]
    before = _h_prime(prep, flat)
    rp = _covering_recon(prep, before)
    share = float(np.mean(before >= rp.good_h))
    asked = 0.9 * share
    n_after = {}
    for objective in ("floor", "coverage"):
        sp = prep.params.search.model_copy(update={"prune_objective": objective})
        _, rep = prune_captures(photos, prep.camera, prep.visibility, rp, sp,
                                min_coverage=asked)
        n_after[objective] = rep.n_after
    assert n_after["coverage"] < n_after["floor"] < N_VIEWS
    params = PlannerParams().model_copy(update={"recon": rp})
    out, rep = photos_at_coverage(photos, _scene(), params, asked)
    assert rep.n_after == n_after["coverage"]
    assert np.mean(_h_prime(prep, [c for v in out for c in v]) >= rp.good_h) >= asked - 1e-9
    _, rep_all = photos_at_coverage(photos, _scene(), params, 1.0)
    assert rep_all.coverage_after == pytest.approx(share, abs=1e-9)  # never below "before"
    with pytest.raises(ValueError, match="coverage must be a share"):
        photos_at_coverage(photos, _scene(), params, 1.5)


def test_the_guard_half_is_a_fixed_half_of_the_samples() -> None:
    for n in (0, 1, 7, 1000):
        g = guard_half(n)
        assert g.shape == (n,) and g.dtype == bool and int(g.sum()) == n // 2
        assert np.array_equal(g, guard_half(n))  # fixed: the same half every time


@settings(max_examples=5, deadline=None)
@given(seed=st.integers(0, 2**16), target=st.floats(0.3, 0.95))
def test_the_split_pass_stops_on_the_half_it_did_not_choose_on(seed: int,
                                                                target: float) -> None:
    prep = _prep()
    photos = _photos(prep, seed)
    flat = [c for v in photos for c in v]
    before = _h_prime(prep, flat)
    rp = _covering_recon(prep, before).model_copy(update={"target_fraction": target})
    sp = prep.params.search.model_copy(update={"prune_objective": "coverage_split"})
    out, rep = prune_captures(photos, prep.camera, prep.visibility, rp, sp)
    kept = [c for v in out for c in v]
    ids = {id(c) for c in flat}
    assert all(id(c) in ids for c in kept) and rep.n_after == len(kept)
    after = _h_prime(prep, kept)
    g = guard_half(before.size)
    share_g = float(np.mean(before[g] >= rp.good_h))
    # the guard half holds the target (or what it had), whatever the choosing half lost
    assert np.mean(after[g] >= rp.good_h) >= min(share_g, target) - 1e-9
    assert rep.coverage_after == pytest.approx(np.mean(after >= rp.good_h), abs=1e-9)
    # deterministic
    again, _ = prune_captures(photos, prep.camera, prep.visibility, rp, sp)
    assert [[id(c) for c in v] for v in again] == [[id(c) for c in v] for v in out]


def test_the_split_pass_prunes_where_the_guard_half_has_room() -> None:
    prep = _prep()
    photos = _photos(prep, 7)
    before = _h_prime(prep, [c for v in photos for c in v])
    rp = _covering_recon(prep, before).model_copy(update={"target_fraction": 0.3})
    assert np.mean(before[guard_half(before.size)] >= rp.good_h) > 0.5
    sp = prep.params.search.model_copy(update={"prune_objective": "coverage_split"})
    out, rep = prune_captures(photos, prep.camera, prep.visibility, rp, sp)
    assert rep.n_after == sum(len(v) for v in out) < N_VIEWS


def test_the_split_pass_of_a_mission_prunes_down_to_its_own_target() -> None:
    """``prune_split_target``: the mission flown to its target_fraction, the split pass
    prunes to the lower share asked (on its guard half), not to target_fraction."""
    p = _short_mission(prune_split_pass=True)
    low = p.model_copy(update={"search": p.search.model_copy(
        update={"prune_split_target": 0.5})})
    at_target, at_low = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (p, low))
    a, b = at_target.metrics["capture_pruning_split"], at_low.metrics["capture_pruning_split"]
    assert a["n_before"] == b["n_before"]  # the same mission up to the split pass
    assert b["n_after"] < a["n_after"]
    assert a["coverage_after"] >= p.recon.target_fraction - 0.05  # the guard is half the samples
    assert 0.45 <= b["coverage_after"] < a["coverage_after"]
    prep = mission_prep.prepare(_scene(), low)
    assert check_plan(at_low, low, prep.space.clearance_m, prep.space.error_bound_m) == []
    # complete against the share it is meant to hold, the split pass's target
    c = at_low.completion
    assert c is not None and c.target == 0.5 and c.complete == (c.coverage >= 0.5)
    assert at_target.completion is not None and at_target.completion.target == 0.92


def test_a_mission_flown_on_past_its_target_is_pruned_back_to_it() -> None:
    """``recon.overshoot_time_fraction``: the same planning as without it up to the target,
    then on until the longest vehicle's time is (1 + it) x what it was: more photos flown
    (the same ones first), a longer mission, and the split pass prunes back to the target."""
    p = _short_mission(prune_split_pass=True)
    over = p.model_copy(update={"recon": p.recon.model_copy(
        update={"overshoot_time_fraction": 0.3})})
    at, on = (plan_mission(_scene(), q, 2, LAUNCH, 4) for q in (p, over))

    def longest_s(plan: Any) -> float:
        return max(float(v.trajectory.duration_s - v.trajectory.start_s) for v in plan.vehicles)

    assert "flown on 30%" in on.metrics["stop_reason"]
    assert "flown on" not in at.metrics["stop_reason"]
    assert on.metrics["capture_pruning"]["n_before"] > at.metrics["capture_pruning"]["n_before"]
    assert longest_s(on) > longest_s(at)
    assert on.metrics["capture_pruning_split"]["coverage_after"] >= p.recon.target_fraction - 0.05
    assert on.completion is not None and on.completion.target == p.recon.target_fraction
    assert on.completion.complete
    prep = mission_prep.prepare(_scene(), over)
    assert check_plan(on, over, prep.space.clearance_m, prep.space.error_bound_m) == []


def test_a_mission_with_surface_groups_is_flown_on_past_its_target_too() -> None:
    """``recon.overshoot_time_fraction`` with ``recon.group_stop``: once the target holds and
    every group is covered, the rounds while flown on are the ordinary ones (RLM tasks), not
    rounds of group tasks (there are none left: the planning stopped on 'no task left on the
    loss map' at the end of the round that reached the target)."""
    p = PlannerParams()
    p = p.model_copy(update={
        "allocation": p.allocation.model_copy(update={"iterations": 30}),
        "recon": p.recon.model_copy(update={"group_stop": True,
                                            "overshoot_time_fraction": 0.3})})
    plan = plan_mission(_scene(), p, 2, LAUNCH, 4)
    assert "then flown on 30%" in plan.metrics["stop_reason"]
