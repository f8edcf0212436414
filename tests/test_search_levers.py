"""The safe-move check's levers (issue 13, part 2: planning time), each against its twin:

- ``fit_segments`` (the failing rows' stretches in one batch) is ``reference_fit_segments``
  (one stretch at a time), bit for bit;
- ``speed_bounds`` (the velocity's Bernstein control points) is never below a segment's sampled
  speed;
- the coarse-first ``SafetyChecker`` (``SearchParams.safe_check_coarse_spacing_m``) decides
  as the fine test does, and every segment it accepts keeps d_clear (+ the test's slack) from
  an obstacle whose clearance is exactly 1-Lipschitz, densely sampled, and the planned
  separation from another vehicle;
- the gains on every n-th point (``SearchParams.gain_stride``) are the query at stride 1 and the
  direct sum over the subsample otherwise;
- the PSO with ``AllocationParams.stall_iterations`` stops early and keeps at least the greedy
  start's cost.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.params import AllocationParams, PlannerParams
from planner.search import (
    CLEARANCE_SLACK_M,
    SEPARATION_SLACK_M,
    SafetyChecker,
    Timeline,
    cruise_velocity,
    evaluate,
    fit_segments,
    reference_fit_segments,
    speed_bounds,
    stop_segments,
)

PARAMS = PlannerParams()
LIM = PARAMS.limits
SPHERE_C = np.array([0.0, 0.0, 20.0])
SPHERE_R_M = 8.0
GROUND_Z_M = 0.0


def _clearance(p: np.ndarray) -> np.ndarray:
    """Distance to a sphere or to the ground, whichever is nearer: exactly 1-Lipschitz."""
    q = np.asarray(p, dtype=np.float64)
    return np.minimum(np.linalg.norm(q - SPHERE_C, axis=-1) - SPHERE_R_M, q[..., 2] - GROUND_Z_M)


def _segments(seed: int, k: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """k search-like moves near the sphere: (p0, v0, a0, p1) (k, 3) each."""
    rng = np.random.default_rng(seed)
    direction = rng.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1)[:, None]
    p0 = SPHERE_C + direction * rng.uniform(SPHERE_R_M + 2.0, SPHERE_R_M + 9.0, (k, 1))
    p0[:, 2] = np.maximum(p0[:, 2], 4.0)
    v0 = cruise_velocity(rng.normal(size=(k, 3)), LIM, 0.8) * rng.uniform(0, 1, (k, 1))
    p1 = p0 + rng.normal(0.0, 6.0, (k, 3))
    return p0, v0, rng.normal(0.0, 0.5, (k, 3)), p1


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 10_000), st.integers(1, 24))
def test_the_batched_fit_is_the_stretch_by_stretch_fit_bit_for_bit(seed: int, k: int) -> None:
    p0, v0, a0, p1 = _segments(seed, k)
    v1 = cruise_velocity(p1 - p0, LIM, 0.8)
    a = fit_segments(p0, v0, a0, p1, v1, LIM, 0.8)
    b = reference_fit_segments(p0, v0, a0, p1, v1, LIM, 0.8)
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)


def test_the_speed_bound_is_never_below_the_sampled_speed() -> None:
    p0, v0, a0, p1 = _segments(7, 60)
    v1 = cruise_velocity(p1 - p0, LIM, 0.8)
    co, T, ok = fit_segments(p0, v0, a0, p1, v1, LIM, 0.8)
    sc, sT = stop_segments(p1, v1, LIM)
    for c, t in ((co[ok], T[ok]), (sc, sT)):
        tau = np.linspace(0.0, 1.0, 2001)[None, :] * t[:, None]
        speed = np.linalg.norm(evaluate(c, tau, 1), axis=-1).max(axis=1)
        bound = speed_bounds(c, t)
        assert np.all(bound >= speed - 1e-9)
        assert np.all(bound <= LIM.v_max_mps * 2)  # within limits: a bound, not a useless one


def test_the_coarse_first_check_accepts_what_the_fine_one_does_and_only_safe_moves() -> None:
    fine = SafetyChecker(_clearance, 0.0, PARAMS.model_copy(update={
        "search": PARAMS.search.model_copy(update={"safe_check_coarse_spacing_m": None})}))
    coarse = SafetyChecker(_clearance, 0.0, PARAMS, coarse_spacing_m=2.0)
    assert fine.coarse_spacing_m is None
    assert PARAMS.search.safe_check_coarse_spacing_m == 2.0  # the default
    # another vehicle crossing the scene, so that separation decides some of the moves
    other_co, other_T, _ = fit_segments(
        np.array([[-30.0, 0.0, 12.0]]), np.zeros((1, 3)), np.zeros((1, 3)),
        np.array([[30.0, 0.0, 12.0]]), np.zeros((1, 3)), LIM, 0.8)
    other = Timeline(np.zeros(1), other_T, other_co)
    n_ok = n_coarse_only = 0
    for seed in range(12):
        p0, v0, a0, p1 = _segments(seed, 40)
        v1 = cruise_velocity(p1 - p0, LIM, 0.8)
        co, T, lim_ok = fit_segments(p0, v0, a0, p1, v1, LIM, 0.8)
        co, T = co[lim_ok], T[lim_ok]
        t0 = np.full(len(T), float(seed))
        ok_f, _, _ = fine.check(co, T, t0, [other], [])
        ok_c, clr, sep = coarse.check(co, T, t0, [other], [])
        assert np.array_equal(ok_c, ok_f)  # the fine test's decisions (1-Lipschitz field)
        tau = np.linspace(0.0, 1.0, 4001)[None, :] * T[:, None]
        pts = evaluate(co, tau, 0)
        true_clr = _clearance(pts).min(axis=1)
        true_sep = np.linalg.norm(pts - other.positions(t0[:, None] + tau), axis=-1).min(axis=1)
        assert np.all(clr <= true_clr + 1e-9)  # the bounds are bounds
        assert np.all(sep <= true_sep + 1e-9)
        assert np.all(true_clr[ok_c] >= PARAMS.safety.d_clear_m + CLEARANCE_SLACK_M)
        assert np.all(true_sep[ok_c] >= PARAMS.safety.planned_separation_m + SEPARATION_SLACK_M)
        n_ok += int(ok_c.sum())
        n_coarse_only += int((clr >= coarse.d_clear + CLEARANCE_SLACK_M + 0.3).sum())
    # the moves are near the obstacle: some are refused, most are not, and most of those are
    # decided by the coarse test alone
    assert 0 < n_ok < 12 * 40
    assert n_coarse_only > n_ok // 2


def test_the_strided_gain_is_the_query_at_stride_1_and_the_subsample_sum_otherwise() -> None:
    from scene_helpers import box_scene

    import planner.mission.prep as mission_prep
    from planner.recon import reference_strided_gain, strided_gain_query

    prep = mission_prep.prepare(box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),)),
                                PARAMS)
    rs, cap = prep.recon, PARAMS.search.capture_gain_cap_h
    assert cap is not None
    rng = np.random.default_rng(11)
    cands = prep.candidates[rng.choice(len(prep.candidates), 40, replace=False)]
    for p in cands[:25]:  # some views stored, so that pair terms and the cap matter
        rs.commit_direction(p, int(np.argmax(rs.query(p, cap)[0])))
    rs.set_gain_gsd_limit(None)
    differs = 0
    for p in cands[25:]:
        full = rs.query(p, cap)[0]
        assert np.allclose(strided_gain_query(rs, p, cap, 1)[0], full, rtol=1e-5, atol=1e-3)
        for stride in (2, 3):
            est = strided_gain_query(rs, p, cap, stride)[0]
            assert np.allclose(est, reference_strided_gain(rs, p, cap, stride), rtol=1e-5,
                               atol=1e-3)
            differs += int(not np.allclose(est, full, rtol=1e-3, atol=1e-2))
    assert differs > 0  # an estimate, not the query


def test_the_pso_stops_once_it_stalls_and_keeps_the_best_it_found(
        monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.alloc.allocation as alloc

    rng = np.random.default_rng(0)
    tasks, starts = rng.uniform(0, 200, (18, 3)), rng.uniform(0, 10, (3, 3))
    dirs = np.zeros((3, 3))
    calls: list[int] = []
    real = alloc.fitness
    swarm_call = alloc.SwarmFitness.__call__  # what the PSO evaluates (= fitness, tested)

    def counted(self: alloc.SwarmFitness, X: np.ndarray) -> np.ndarray:
        calls.append(1)
        return swarm_call(self, X)

    monkeypatch.setattr(alloc.SwarmFitness, "__call__", counted)
    p = AllocationParams(stall_iterations=10)
    seqs = alloc.allocate(tasks, starts, dirs, p)
    assert 10 <= len(calls) < p.iterations  # stopped early
    assert sorted(t for s in seqs for t in s) == list(range(18))
    calls.clear()
    full = alloc.allocate(tasks, starts, dirs, AllocationParams())
    assert len(calls) == AllocationParams().iterations

    def cost(s: list[list[int]]) -> float:
        x = alloc.encode(s, 18)[None, :]
        return float(real(x, tasks, starts, dirs, p, alloc._default_d_ref(tasks, starts))[0])

    greedy = alloc.greedy_sequences(tasks, starts)
    assert cost(seqs) <= cost(greedy) + 1e-12  # the greedy start is a particle
    assert cost(full) <= cost(seqs) + 1e-12  # the full run only improves on it
