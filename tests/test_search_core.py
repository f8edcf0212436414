"""planner.search.hybrid_astar and planner.search.kernels: kernels, safety checks and Algorithm
1."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from search_helpers import demo_prep

from planner.mission import min_clearance, min_separation
from planner.params import PlannerParams, VehicleLimits
from planner.search import (
    Keepout,
    PathSearch,
    StartState,
    Timeline,
    evaluate,
    fit_segments,
    geometric_energy,
    jerk_energy,
    min_distance_to_others,
    quintic_coeffs,
    stop_segments,
)
from planner.traj import PiecewiseQuintic, hold

vec = st.lists(st.floats(-20, 20), min_size=3, max_size=3)


@settings(max_examples=40, deadline=None)
@given(vec, vec, vec, vec, vec, vec, st.floats(0.3, 8.0))
def test_quintic_meets_its_boundary_states(p0, v0, a0, p1, v1, a1, T):
    args = [np.array([x], dtype=float) for x in (p0, v0, a0, p1, v1, a1)]
    c = quintic_coeffs(*args, np.array([T]))
    tau = np.array([[0.0, T]])
    for order, (lo, hi) in enumerate(((args[0], args[3]), (args[1], args[4]),
                                      (args[2], args[5]))):
        got = evaluate(c, tau, order)[0]
        scale = 1.0 + np.abs(np.concatenate([lo, hi])).max()
        assert np.allclose(got[0], lo[0], atol=1e-7 * scale * (1 + T) ** 3)
        assert np.allclose(got[1], hi[0], atol=1e-7 * scale * (1 + T) ** 3)


def test_jerk_energy_closed_form_matches_quadrature_and_rest_to_rest():
    rng = np.random.default_rng(1)
    p = [rng.normal(size=(4, 3)) for _ in range(6)]
    T = rng.uniform(0.5, 4.0, size=4)
    c = quintic_coeffs(*p, T)
    ts = np.linspace(0.0, 1.0, 20001)[None, :] * T[:, None]
    num = np.trapezoid((evaluate(c, ts, 3) ** 2).sum(axis=-1), ts, axis=1)
    assert np.allclose(jerk_energy(c, T), num, rtol=1e-6)
    z = np.zeros((1, 3))
    d = np.array([[12.0, 0.0, 0.0]])
    rest = quintic_coeffs(z, z, z, d, z, z, np.array([3.0]))
    assert math.isclose(float(geometric_energy(rest, np.array([3.0]))[0]), 720 * 144.0,
                        rel_tol=1e-9)


def test_fit_segments_respect_limits_and_stop_segments_end_at_rest():
    lim = VehicleLimits()
    p0 = np.zeros((3, 3))
    v0 = np.array([[4.0, 0, 0], [0, 4.0, 0], [0, 0, -0.8]])
    p1 = np.array([[-5.0, 3, 0], [6.0, 0, 5], [0, 10, 0]])
    v1 = np.array([[0.0, 4, 0], [3.0, 0, 0], [0, 0, 0]])
    c, T, ok = fit_segments(p0, v0, np.zeros((3, 3)), p1, v1, lim, 0.8, tries=20)
    assert ok.all()
    for k in range(3):
        cc = np.zeros((1, 4, 6))
        cc[0, :3] = c[k]
        assert PiecewiseQuintic([0.0], [T[k]], cc).check_limits(lim) == []
    sc, sT = stop_segments(p1, v1, lim)
    end_v = evaluate(sc, sT[:, None], 1)[:, 0]
    assert np.allclose(end_v, 0.0, atol=1e-9)
    for k in range(3):
        cc = np.zeros((1, 4, 6))
        cc[0, :3] = sc[k]
        assert PiecewiseQuintic([0.0], [sT[k]], cc).check_limits(lim) == []


def test_timeline_and_keepout_distances():
    tr = hold([1.0, 2.0, 3.0], 0.0, 10.0)
    tl = Timeline(np.asarray(tr.t0_s), np.asarray(tr.T_s), np.asarray(tr.coeffs)[:, :3])
    assert np.allclose(tl.positions(np.array([0.0, 5.0, 10.0])), [[1, 2, 3]] * 3)
    ko = Keepout(np.array([0.0, 0.0]), 0.0, 10.0)
    pts = np.array([[[3.0, 4.0, 5.0], [0.0, 0.0, 14.0]]])
    assert np.allclose(ko.distance(pts), [[5.0, 4.0]])
    # before t = 0 the keep-outs cover the other vehicle; after its end it holds its last point
    before = min_distance_to_others(pts, np.array([[-2.0, -1.0]]), [tl], [])
    assert math.isinf(float(before[0]))
    after = min_distance_to_others(pts, np.array([[20.0, 30.0]]), [tl], [])
    assert math.isclose(float(after[0]), math.sqrt(12.0))


def _traj(steps, t0=0.0) -> PiecewiseQuintic:
    c = np.zeros((len(steps), 4, 6))
    c[:, :3] = np.array([s.coeffs for s in steps])
    T = np.array([s.T_s for s in steps])
    return PiecewiseQuintic(t0 + np.concatenate([[0.0], np.cumsum(T)[:-1]]), T, c)


def _start(prep, xy=(0.0, -34.0), z=12.0) -> StartState:
    return StartState(np.array([xy[0], xy[1], z]), np.zeros(3), np.zeros(3), 0.0, None)


def test_search_reaches_its_task_safely():
    prep = demo_prep()
    task = np.array([-30.0, 30.0])
    with prep.search:  # the shared prep's search: its worker thread ends with the test
        res = prep.search.search(_start(prep), task, [], [])
    assert res.reached, res.reason
    end = res.steps[-1].end_pos
    assert np.linalg.norm(end[:2] - task) <= prep.params.search.d_end_m
    assert sum(s.cand >= 0 for s in res.steps) >= prep.params.search.min_views_per_task
    tr = _traj(res.steps)
    d, _ = min_clearance(tr, prep.space.clearance_m, prep.space.error_bound_m)
    assert d >= prep.params.safety.d_clear_m
    assert tr.check_limits(prep.params.limits) == []
    # every chosen viewpoint is a candidate and its direction one of the camera's set
    yaw, pitch = prep.camera.directions()
    for s in res.steps:
        assert np.allclose(s.end_pos, prep.candidates[s.cand])
        assert np.any(np.isclose(yaw, s.yaw_rad) & np.isclose(pitch, s.pitch_rad))


def test_search_keeps_separation_from_another_vehicle():
    prep = demo_prep()
    task = np.array([0.0, 30.0])
    with prep.search:
        _search_around_a_blocker(prep, task)


def _search_around_a_blocker(prep, task) -> None:
    free = prep.search.search(_start(prep), task, [], [])
    assert free.reached
    # another vehicle hovers on the free path's route for the whole time: the search must
    # route around it (or fail), never through it
    blocker_pos = free.steps[len(free.steps) // 2].end_pos
    other = hold(blocker_pos, 0.0, 600.0)
    tl = Timeline(np.asarray(other.t0_s), np.asarray(other.T_s), np.asarray(other.coeffs)[:, :3])
    res = prep.search.search(_start(prep), task, [tl], [])
    assert res.steps, res.reason
    d, _ = min_separation(_traj(res.steps), other, after_end="ignore")
    assert d >= prep.params.safety.d_safe_m
    # a launch column keep-out is respected too
    ko = Keepout(blocker_pos[:2].copy(), 0.0, 40.0)
    res2 = prep.search.search(_start(prep), task, [], [ko])
    _, pos = _traj(res2.steps).sample(0.05)
    assert float(np.min(np.linalg.norm(pos[:, :2] - blocker_pos[:2], axis=1))) >= 5.0


def test_unreachable_task_is_reported_not_faked():
    prep = demo_prep()
    params = PlannerParams()
    params = params.model_copy(update={"search": params.search.model_copy(
        update={"max_expansions": 30})})
    # a search over a small cluster of candidates far from the task cannot reach it
    near = prep.candidates[np.linalg.norm(prep.candidates[:, :2] - [0.0, -30.0], axis=1) < 12]
    with PathSearch(near, prep.space.clearance_m, prep.space.error_bound_m, prep.recon,
                    *prep.camera.directions(), params, 7.0, 5.0, prep.c_ref) as ps:
        res = ps.search(_start(prep, z=float(near[0, 2])), np.array([0.0, 400.0]), [], [])
    assert not res.reached
    assert res.reason
    for s in res.steps:
        assert s.cand >= 0 or s.cand == -1


def test_safety_check_is_never_more_optimistic_than_the_exact_checks():
    """Random segments around the demo buildings and a crossing vehicle: whatever the fast batch
    check accepts, planner.mission.separation's exact separation and guaranteed clearance accept
    too."""
    prep = demo_prep()
    sf = prep.params.safety
    rng = np.random.default_rng(5)
    k = 300
    p0 = prep.candidates[rng.integers(0, len(prep.candidates), k)]
    p1 = p0 + rng.normal(scale=6.0, size=(k, 3))
    v0 = rng.normal(scale=2.0, size=(k, 3)) * [1, 1, 0.3]
    v1 = rng.normal(scale=2.0, size=(k, 3)) * [1, 1, 0.3]
    c, T, ok_lim = fit_segments(p0, v0, np.zeros((k, 3)), p1, v1, prep.params.limits, 0.8)
    other = min_jerk_path(p0[0], p1[0])
    tl = Timeline(np.asarray(other.t0_s), np.asarray(other.T_s), np.asarray(other.coeffs)[:, :3])
    ok, _, _ = prep.search.safety.check(c, T, 0.0, [tl], [])
    ok &= ok_lim
    assert 10 < ok.sum() < k  # the sample exercises both outcomes
    for i in np.flatnonzero(ok):
        cc = np.zeros((1, 4, 6))
        cc[0, :3] = c[i]
        tr = PiecewiseQuintic([0.0], [T[i]], cc)
        assert min_clearance(tr, prep.space.clearance_m, prep.space.error_bound_m)[0] >= \
            sf.d_clear_m
        assert min_separation(tr, other)[0] >= sf.d_safe_m


def min_jerk_path(a, b) -> PiecewiseQuintic:
    from planner.traj import min_jerk_through

    return min_jerk_through(np.array([a, b + np.array([0.0, 0.0, 1.0])]), None, None, None)
