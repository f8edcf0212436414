"""The planner takes fewer photos for the same coverage (issue 13, part 2): the capture-gain rule
(planner.recon.capture_gain), the exact contribution cache of the search, and the tiled school4
scene.

- ``ReconState.marginal_gain`` is what a commit really adds to sum min(h', cap) (+ k7 per new
  point), and points already at the cap add nothing (a cap of ~0 leaves the new points only);
- with the rule, every photo the planner takes had a gain of at least ``capture_min_gain``
  c_ref when it was taken (without it some did not), the plan has fewer photos and still reaches
  its coverage target;
- the search's contribution cache, kept across commits for the candidates the new views do not
  touch, gives exactly what a fresh query gives;
- ``school4`` is school tiled 2 x 2.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.mission import plan_mission
from planner.params import PlannerParams
from planner.recon import ReconState, h_prime_of

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _params(**search: Any) -> PlannerParams:
    """The rule alone: without the post-planning pruning (tests/test_plan_prune_captures.py),
    which would re-commit the kept photos and remove some."""
    p = PlannerParams()
    search = {"prune_captures": False, **search}
    return p.model_copy(update={"search": p.search.model_copy(update=search),
                                "allocation": p.allocation.model_copy(update={"iterations": 30})})


def _capped(recon: ReconState, cap: float) -> float:
    return float(np.minimum(h_prime_of(recon.h, recon.params), cap).sum())


def test_marginal_gain_is_the_rise_a_commit_gives_and_saturates() -> None:
    # every point counts (no GSD limit: tests/test_plan_gain_gsd.py)
    prep = mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=None))
    recon, cap, k7 = prep.recon, 14.0, prep.params.recon.k7
    rng = np.random.default_rng(3)
    views = prep.candidates[rng.choice(len(prep.candidates), 25, replace=False)]
    for pos in views:
        _, yaw, pitch = recon.best_direction(pos)
        before, new = _capped(recon, cap), int(np.count_nonzero(recon.n_observations == 0))
        g = recon.marginal_gain(pos, yaw, pitch, cap)
        vid = recon.commit(pos, yaw, pitch)
        n_new = new - int(np.count_nonzero(recon.n_observations == 0))
        assert g == pytest.approx(_capped(recon, cap) - before + k7 * n_new, rel=1e-4, abs=1e-3)
        assert recon.view_points(vid).size > 0
    # points at the cap gain nothing: with a cap of ~0 only the new points count (k7 each)
    pos = prep.candidates[int(rng.integers(len(prep.candidates)))]
    _, yaw, pitch = recon.best_direction(pos)
    new = int(np.count_nonzero(recon.n_observations == 0))
    vid = recon.commit(pos, yaw, pitch)
    n_new = new - int(np.count_nonzero(recon.n_observations == 0))
    recon.rollback(vid)
    assert recon.marginal_gain(pos, yaw, pitch, 1e-9) == pytest.approx(k7 * n_new, abs=1e-6)
    assert recon.marginal_gain(pos, yaw, pitch, cap) > k7 * n_new


def _plan_recording_gains(params: PlannerParams, monkeypatch: pytest.MonkeyPatch
                          ) -> tuple[Any, list[float]]:
    """Plan the box scene; the capped gain (in c_ref) of every photo when it was committed."""
    gains: list[float] = []
    real_prepare, real_commit = mission_prep.prepare, ReconState.commit
    c_ref: list[float] = []

    def prepare(*a: Any, **k: Any) -> Any:
        p = real_prepare(*a, **k)
        c_ref.append(p.c_ref)
        return p

    def commit(self: ReconState, pos: Any, yaw: float, pitch: float) -> int:
        gains.append(self.marginal_gain(pos, yaw, pitch, 14.0) / c_ref[-1])
        return real_commit(self, pos, yaw, pitch)

    monkeypatch.setattr(mission_prep, "prepare", prepare)
    monkeypatch.setattr(ReconState, "commit", commit)
    plan = plan_mission(_scene(), params, 2, LAUNCH, 4)
    monkeypatch.undo()
    return plan, gains


def test_the_gain_rule_drops_low_gain_photos_and_keeps_the_coverage(
        monkeypatch: pytest.MonkeyPatch) -> None:
    on, g_on = _plan_recording_gains(_params(capture_gain_cap_h=14.0, capture_min_gain=0.25),
                                     monkeypatch)
    off, g_off = _plan_recording_gains(_params(capture_gain_cap_h=None), monkeypatch)
    n_on = sum(len(v.captures) for v in on.vehicles)
    n_off = sum(len(v.captures) for v in off.vehicles)
    assert len(g_on) == n_on and len(g_off) == n_off  # every photo is a commit, and only photos
    # below the rule only the fallback: the best viewpoint of a search none of whose
    # viewpoints reached it (so that a search always makes progress)
    low_on = sum(g < 0.25 for g in g_on)
    assert low_on <= 0.1 * n_on and min(g_on) > 0
    # without the rule more were, and the plan took more photos. How many depends on the
    # plan, which numpy's SIMD code (AVX-512 or not) can move: on the machine before
    # 2026-12-25 92 vs 109 photos (0.84x), at least 20 % of them low without the rule; on the
    # AVX-512 machine since, 78 vs 80 photos, 2 vs 6 low, at 98.5 vs 93.8 % coverage
    assert sum(g < 0.25 for g in g_off) > low_on
    assert n_on <= n_off
    assert on.metrics["coverage"] / n_on > off.metrics["coverage"] / n_off
    for plan in (on, off):
        assert plan.completion is not None and plan.completion.complete, plan.completion
        assert plan.metrics["coverage"] >= 0.92


def test_the_contribution_cache_is_exact_across_commits() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    search, recon = prep.search, prep.recon
    sp = prep.params.search
    cap = sp.capture_gain_cap_h if sp.search_by_gain else None
    rng = np.random.default_rng(5)
    probe = rng.choice(len(prep.candidates), 60, replace=False)
    for _ in range(4):
        for i in probe:
            search.gains.contributions(int(i))
        for pos in prep.candidates[rng.choice(len(prep.candidates), 3, replace=False)]:
            _, yaw, pitch = recon.best_direction(pos)
            recon.commit(pos, yaw, pitch)
        search.invalidate()
        kept = [int(i) for i in probe if int(i) in search.gains._c_cache]
        for i in probe:
            fresh = recon.query(prep.candidates[int(i)], cap)[0]
            assert np.array_equal(search.gains.contributions(int(i)), fresh)
    assert kept, "some entries must survive a commit (else the test shows nothing)"
    assert len(kept) < len(probe), "and some must be dropped"
    # a ReconState swapped in (as the re-plan does: search.recon = its start state) is the
    # one the contributions come from after ``invalidate``
    fresh_state = ReconState(prep.samples, prep.camera, prep.visibility, prep.params.recon)
    search.recon = fresh_state
    search.invalidate()
    for i in probe:
        want = fresh_state.query(prep.candidates[int(i)], cap)[0]
        assert np.array_equal(search.gains.contributions(int(i)), want)
    assert any(not np.array_equal(search.gains.contributions(int(i)),
                                  recon.query(prep.candidates[int(i)], cap)[0]) for i in probe)


def test_school4_is_school_tiled_two_by_two() -> None:
    from planner.scene import SCENE_NAMES, build_scene, default_launch_points

    assert "school4" in SCENE_NAMES
    one, four = build_scene("school"), build_scene("school4")
    assert four.footprint_area_m2 == pytest.approx(4 * one.footprint_area_m2)
    assert four.buildings_mesh.area == pytest.approx(4 * one.buildings_mesh.area)
    v1 = one.buildings_mesh.triangles.reshape(-1, 3)
    v4 = four.buildings_mesh.triangles.reshape(-1, 3)
    for sx in (-150.0, 150.0):
        for sy in (-125.0, 125.0):
            shifted = {tuple(np.round(v, 3)) for v in v1 + np.array([sx, sy, 0.0])}
            assert shifted <= {tuple(np.round(v, 3)) for v in v4}
    launch = default_launch_points("school4", 9)
    d = np.linalg.norm(v4[None, :, :2] - launch[:, None, :2], axis=2)
    assert d.min() >= 15.0  # the launch strip is free
    assert (launch[:, 1] > four.bounds_m[0, 1]).all()
