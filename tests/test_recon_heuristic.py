"""w, h, h' (eq. 1-6), contribution (eq. 7, 8, 15) and the incremental ReconState."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import Samples, grid_samples, ground, town_scene

from planner.params import CameraParams, ReconParams
from planner.recon import (
    Camera,
    ReconState,
    Visibility,
    h_prime_of,
    point_contributions,
    reference_h,
    w_pair,
)

P = ReconParams()
DMAX = 40.0
S = np.zeros(3)
N = np.array([0.0, 0.0, 1.0])
A = math.pi / 8
V_TOP = np.array([0.0, 0.0, 10.0])
V_EAST = 10 * np.array([math.sin(A), 0.0, math.cos(A)])
V_WEST = 10 * np.array([-math.sin(A), 0.0, math.cos(A)])


def test_w_hand_computed() -> None:
    # alpha = pi/8, d_m = 10, theta_m = pi/8:
    # w1 = 1/(1+exp(-32 pi/16)) = 0.998136, w2 = 1 - 1/(1+exp(8 pi/8)) = 0.958576,
    # w3 = 1 - 10/40 = 0.75, cos(pi/8) = 0.923880  ->  0.662969
    assert w_pair(S, N, V_TOP, V_EAST, P, DMAX) == pytest.approx(0.662969, abs=1e-6)
    # alpha = pi/4: w2 = 0.5, w1 ~ 1 -> 0.5 * 0.75 * 0.923880 = 0.346455
    assert w_pair(S, N, V_EAST, V_WEST, P, DMAX) == pytest.approx(0.346455, abs=1e-6)
    # symmetric
    assert w_pair(S, N, V_EAST, V_TOP, P, DMAX) == w_pair(S, N, V_TOP, V_EAST, P, DMAX)
    # beyond d_max: w3 = 0
    assert w_pair(S, N, V_TOP, 5 * V_EAST, P, DMAX) == 0.0


def test_w_same_position_value() -> None:
    # alpha = 0: w1 = 1/(1+exp(2 pi)) = 0.0018639, w2 = 1 - 1/(1+exp(2 pi)) = 0.9981361,
    # w3 = 0.75, cos 0 = 1
    assert w_pair(S, N, V_TOP, V_TOP, P, DMAX) == pytest.approx(0.0018639 * 0.9981361 * 0.75,
                                                                rel=1e-4)


def test_h_prime_hand_values() -> None:
    # h' = 2 h_max (0.5 - 1/(1+exp(k3 h))): exp(k3 h) = 3 -> 2*20*0.25 = 10; = 4 -> 12
    hs = np.array([0.0, math.log(3) / 0.24, math.log(4) / 0.24, 1e6])
    assert h_prime_of(hs, P) == pytest.approx([0.0, 10.0, 12.0, 20.0])


@settings(deadline=None)
@given(st.floats(0, 1e4), st.floats(0, 1e4))
def test_h_prime_monotone_bounded(a: float, b: float) -> None:
    lo, hi = min(a, b), max(a, b)
    hp = h_prime_of(np.array([lo, hi]), P)
    assert 0.0 <= hp[0] <= hp[1] <= P.h_max


def test_point_contribution_zero_over_zero() -> None:
    assert point_contributions([0.0, 1.0], [0.0, 2.0], P).tolist() == pytest.approx(
        [0.0, 0.5 * float(h_prime_of(2.0, P))])


def _plane_state(max_obs: int = 64) -> tuple[ReconState, Samples]:
    mesh = ground(40, 40)
    pts = np.array([[20.0, 20.0, 0.0], [22.0, 20.0, 0.0]])
    smp = Samples(pts, np.tile(N, (2, 1)), np.zeros(2, np.int64), np.ones(2, bool))
    cam = Camera(CameraParams(d_max_override_m=DMAX))
    vis = Visibility(mesh, smp, cam)
    return ReconState(smp, cam, vis, ReconParams(max_obs_per_point=max_obs)), smp


def test_h_three_views_hand_computed() -> None:
    st_, _ = _plane_state()
    s = np.array([20.0, 20.0, 0.0])
    nadir = -math.pi / 2
    assert st_.contribution(s + V_TOP, 0.0, nadir) == pytest.approx(2 * P.k7)  # 2 new points
    st_.commit(s + V_TOP, 0.0, nadir)
    assert st_.h[0] == 0.0
    # second view: one pair, h = 0.662969 at point 0; eq. 7: h0/h = 1 -> c = h'(h) (+ no new)
    hp = float(h_prime_of(0.662969, P))
    c2 = st_.contribution(s + V_EAST, 0.0, nadir)
    st_.commit(s + V_EAST, 0.0, nadir)
    assert st_.h[0] == pytest.approx(0.662969, abs=1e-5)
    assert c2 == pytest.approx(hp + float(h_prime_of(st_.h[1], P)), abs=1e-4)
    st_.commit(s + V_WEST, 0.0, nadir)
    # h = 2 * 0.662969 + 0.346455 = 1.672393
    assert st_.h[0] == pytest.approx(1.672393, abs=1e-5)
    assert st_.n_views == 3


def test_max_obs_rule_and_rollback() -> None:
    st_, smp = _plane_state(max_obs=2)
    s = np.array([20.0, 20.0, 0.0])
    views = [s + V_TOP, s + V_EAST, s + V_WEST, s + np.array([0.0, 6.0, 9.0])]
    for v in views:
        st_.commit(v, 0.0, -math.pi / 2)
    vis_sets = [st_.view_points(i) for i in range(4)]
    ref = reference_h([(v, 0.0, -math.pi / 2) for v in views], smp.points, smp.normals,
                      vis_sets, st_.params, DMAX)
    assert st_.h == pytest.approx(ref, abs=1e-5)
    st_.rollback(2)
    ref2 = reference_h([(v, 0.0, -math.pi / 2) for v in views[:2]], smp.points, smp.normals,
                       vis_sets[:2], st_.params, DMAX)
    assert st_.h == pytest.approx(ref2, abs=1e-6)
    with pytest.raises(ValueError):
        st_.rollback(5)


@functools.cache
def _town() -> tuple[Samples, Camera, Visibility, np.ndarray]:
    mesh = town_scene(2, 30.0, seed=5)
    smp = grid_samples(mesh, 3.0, seed=2)
    cam = Camera(CameraParams(n_yaw=6))
    vis = Visibility(mesh, smp, cam)
    rng = np.random.default_rng(11)
    lo, hi = mesh.bounds
    cands = rng.uniform(np.asarray(lo) + np.array([0, 0, 5]), [hi[0], hi[1], hi[2] + 10], (400, 3))
    cands = cands[~mesh.contains(cands)]
    vis.precompute(cands)
    return smp, cam, vis, cands


def _h0_brute(views: list[np.ndarray], vsets: list[np.ndarray], i: int, smp: Samples,
              params: ReconParams, d_max: float) -> dict[int, float]:
    """h0(s, V, v_i) (eq. 8) with the storage rule, per point view i sees."""
    out: dict[int, float] = {}
    for k in vsets[i]:
        obs = [j for j in range(len(views)) if k in set(vsets[j].tolist())]
        a = obs.index(i)
        tot = 0.0
        for b, j in enumerate(obs):
            if j == i or min(a, b) >= params.max_obs_per_point:
                continue
            tot += w_pair(smp.points[k], smp.normals[k], views[i], views[j], params, d_max)
        out[int(k)] = tot
    return out


def test_incremental_equals_from_scratch() -> None:
    smp, cam, vis, cands = _town()
    params = ReconParams(max_obs_per_point=3)
    st_ = ReconState(smp, cam, vis, params)
    yaw, pitch = cam.directions()
    views: list[np.ndarray] = []
    centre = cands.mean(axis=0)
    near = cands[np.argsort(np.linalg.norm(cands[:, :2] - centre[:2], axis=1))]
    for i in range(12):
        c, best = st_.query(near[i])
        # query == contribution for every direction, and == the view's c right after commit
        for k in (0, best, len(yaw) - 1):
            assert c[k] == pytest.approx(st_.contribution(near[i], yaw[k], pitch[k]), rel=1e-4,
                                         abs=1e-4)
        vid = st_.commit_direction(near[i], best)
        assert st_.view_contribution(vid) == pytest.approx(c[best], rel=1e-4, abs=1e-4)
        views.append(near[i])
        assert np.array_equal(st_.view_points(vid), vis.reference_visible(near[i], yaw[best],
                                                                           pitch[best]))
    vsets = [st_.view_points(i) for i in range(len(views))]
    ref = reference_h([(v, 0.0, 0.0) for v in views], smp.points, smp.normals, vsets, params,
                      cam.d_max_m)
    assert st_.h == pytest.approx(ref, rel=1e-4, abs=1e-5)
    assert st_.n_observations.max() > params.max_obs_per_point  # the storage rule was used
    # eq. 7 for an earlier view, with h0 over all other views (later ones included)
    i = 2
    h0 = _h0_brute(views, vsets, i, smp, params, cam.d_max_m)
    ks = np.array(sorted(h0))
    expect = point_contributions(np.array([h0[k] for k in ks]), ref[ks], params).sum()
    expect += params.k7 * st_._views[i].n_new
    assert st_.view_contribution(i) == pytest.approx(expect, rel=1e-4, abs=1e-4)
    # copy is independent; rollback restores
    cp = st_.copy()
    st_.rollback(6)
    ref6 = reference_h([(v, 0.0, 0.0) for v in views[:6]], smp.points, smp.normals, vsets[:6],
                       params, cam.d_max_m)
    assert st_.h == pytest.approx(ref6, rel=1e-4, abs=1e-5)
    assert cp.h == pytest.approx(ref, rel=1e-4, abs=1e-5)
    assert cp.n_views == 12 and st_.n_views == 6
    assert 0.0 <= st_.coverage_fraction() <= 1.0
    assert st_.mean_h_prime() == pytest.approx(float(h_prime_of(ref6, params).mean()))


@settings(max_examples=25, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 399), st.integers(0, 23)), min_size=1, max_size=8))
def test_commit_never_lowers_h(seq: list[tuple[int, int]]) -> None:
    smp, cam, vis, cands = _town()
    st_ = ReconState(smp, cam, vis, ReconParams(max_obs_per_point=4))
    prev = st_.h.copy()
    prev_cov = st_.coverage_fraction()
    for ci, k in seq:
        st_.commit_direction(cands[ci % len(cands)], k)
        now = st_.h.copy()
        assert np.all(now >= prev)
        assert st_.coverage_fraction() >= prev_cov
        prev, prev_cov = now, st_.coverage_fraction()


def test_view_terms_reproduce_query() -> None:
    smp, cam, vis, cands = _town()
    st_ = ReconState(smp, cam, vis, ReconParams())
    for i in range(5):
        st_.commit_direction(cands[i], int(st_.query(cands[i])[1]))
    vt = st_.view_terms(cands[7])
    per = point_contributions(vt.delta_h, vt.h + vt.delta_h, st_.params) + 0.4 * vt.is_new
    assert vt.fov.astype(float) @ per == pytest.approx(st_.query(cands[7])[0], rel=1e-4,
                                                       abs=1e-4)


def test_stored_observations_are_read_only_views_that_follow_the_state() -> None:
    smp, cam, vis, cands = _town()
    st_ = ReconState(smp, cam, vis, ReconParams(max_obs_per_point=2))
    obs = st_.stored_observations()
    for i in range(6):
        st_.commit_direction(cands[i], int(st_.query(cands[i])[1]))
    # views of the state's arrays: they follow the commits made after they were taken
    assert np.array_equal(obs.h, st_.h) and np.array_equal(obs.n_seen, st_.n_observations)
    assert obs.n_seen.max() > st_.max_obs  # some point has unstored views
    assert np.array_equal(np.minimum(obs.n_seen, st_.max_obs), obs.n_stored)
    filled = np.arange(st_.max_obs)[None, :] < obs.n_stored[:, None]
    assert np.allclose(np.linalg.norm(obs.obs_u[filled], axis=1), 1.0, atol=1e-5)
    assert np.all(obs.obs_d[filled] > 0) and not np.any(obs.obs_d[~filled])
    for a in (obs.h, obs.n_seen, obs.n_stored, obs.obs_u, obs.obs_d, obs.obs_cos):
        with pytest.raises(ValueError, match="read-only"):
            a[0] = 0
    st_.rollback(2)
    assert np.array_equal(obs.h, st_.h) and np.array_equal(obs.n_seen, st_.n_observations)
