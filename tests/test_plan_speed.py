"""The planner's fast paths against their reference twins (issue 13, part 2: planning time).

- ``ReconState.query`` with a cap sums the pair terms only for points below the cap and tests
  the field of view only for points that gain: it gives what the full sum
  (``reference_query``) gives (up to float32 rounding of the sum), on a state where many points
  are at the cap;
- ``within_limits`` (einsum over a fixed basis) gives the Horner reference's verdicts, and its
  two-operand contraction the former three-operand one's samples bit for bit;
- ``Visibility.prefetch`` caches exactly the sets one ``view_set`` call each computes;
- ``segment_boxes`` (Bernstein control points) holds every sampled point of its segment;
- ``SafetyChecker.check`` skips the other vehicles its boxes prove far, with the same verdict as
  sampling all of them, and its separation stays a lower bound of the sampled one;
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.params import PlannerParams
from planner.recon import Visibility, h_prime_of, reference_query
from planner.search import (
    SafetyChecker,
    Timeline,
    min_distance_to_others,
    quintic_coeffs,
    reference_scaled_limits,
    reference_segment_boxes,
    reference_within_limits,
    scaled_limits,
    segment_boxes,
    within_limits,
)


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def test_capped_query_equals_the_full_sum() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    recon, cap = prep.recon, 14.0
    rng = np.random.default_rng(11)
    probe = prep.candidates[rng.choice(len(prep.candidates), 40, replace=False)]
    at_cap = 0
    for _round in range(3):
        for pos in prep.candidates[rng.choice(len(prep.candidates), 30, replace=False)]:
            _, yaw, pitch = recon.best_direction(pos)
            recon.commit(pos, yaw, pitch)
        for pos in probe:
            fast, b = recon.query(pos, cap)
            ref, rb = reference_query(recon, pos, cap)
            # the same per-point terms; only the float32 sum over fewer (non-zero) terms rounds
            # differently
            np.testing.assert_allclose(fast, ref, rtol=1e-5, atol=1e-4 * max(1.0, ref.max()))
            assert fast[rb] >= fast[b] - 1e-4 * max(1.0, ref.max())
            idx = recon.visibility.view_set(pos).indices
            at_cap += int(np.count_nonzero(h_prime_of(recon.h[idx], recon.params) >= cap))
        # the uncapped query (eq. 15) is the reference's too
        assert np.array_equal(recon.query(probe[0])[0], reference_query(recon, probe[0])[0])
    assert at_cap > 0, "no point reached the cap: the test shows nothing"


def test_prefetch_caches_the_sets_view_set_computes() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    vis = prep.visibility
    fresh = Visibility(prep.scene.mesh, prep.samples, prep.camera)
    rng = np.random.default_rng(2)
    pos = prep.candidates[rng.choice(len(prep.candidates), 50, replace=False)]
    far = np.array([[500.0, 500.0, 30.0]])  # sees nothing
    batch = np.vstack([pos, pos[:5], far])  # duplicates are computed once
    assert fresh.prefetch(batch) == 51
    assert fresh.prefetch(batch) == 0  # all cached now
    for p in batch:
        a, b = fresh.view_set(p), vis.view_set(p)
        assert np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.offsets, b.offsets)
        assert np.array_equal(a.cos_incidence, b.cos_incidence)
    assert fresh.view_set(far[0]).size == 0
    assert sum(fresh.view_set(p).size for p in pos) > 0


def _random_segments(rng: np.random.Generator, k: int, spread_m: float
                     ) -> tuple[np.ndarray, np.ndarray]:
    p0, p1 = rng.uniform(-spread_m, spread_m, (2, k, 3))
    v0, v1, a0 = rng.uniform(-3, 3, (3, k, 3))
    T = rng.uniform(1.0, 8.0, k)
    return quintic_coeffs(p0, v0, a0, p1, v1, np.zeros((k, 3)), T), T


def test_segment_boxes_hold_the_sampled_curves() -> None:
    rng = np.random.default_rng(4)
    co, T = _random_segments(rng, 200, 30.0)
    lo, hi = segment_boxes(co, T)
    rlo, rhi = reference_segment_boxes(co, T)
    assert (lo <= rlo + 1e-9).all() and (hi >= rhi - 1e-9).all()
    # and not uselessly loose: a straight constant-speed leg's box is the leg's own box
    line = quintic_coeffs(np.zeros((1, 3)), np.ones((1, 3)), np.zeros((1, 3)),
                          np.full((1, 3), 4.0), np.ones((1, 3)), np.zeros((1, 3)),
                          np.array([4.0]))
    llo, lhi = segment_boxes(line, np.array([4.0]))
    assert np.allclose(llo, 0.0) and np.allclose(lhi, 4.0)


def _timeline(rng: np.random.Generator, centre: np.ndarray, n: int) -> Timeline:
    co, T = _random_segments(rng, n, 6.0)
    co[:, :, 0] += centre
    return Timeline(np.concatenate([[0.0], np.cumsum(T)[:-1]]), T, co)


def test_the_box_screen_keeps_the_safety_verdict() -> None:
    params = PlannerParams()
    fast = SafetyChecker(lambda p: np.full(len(p), 50.0), 0.1, params)
    ref = SafetyChecker(lambda p: np.full(len(p), 50.0), 0.1, params)
    ref.box_margin_m = math.inf  # nothing counts as far: every vehicle is sampled
    rng = np.random.default_rng(9)
    n_far = n_ok = n_bad = 0
    for trial in range(60):
        others = [_timeline(rng, rng.uniform(-60, 60, 3), 12) for _ in range(3)]
        co, T = _random_segments(rng, 16, 8.0)
        t0 = float(rng.uniform(-5.0, 40.0))
        ok_f, _, sep_f = fast.check(co, T, t0, others, [])
        ok_r, _, sep_r = ref.check(co, T, t0, others, [])
        assert np.array_equal(ok_f, ok_r), trial
        assert (sep_f <= sep_r + 1e-9).all()
        pts = co[:, :, 0]  # segment start points: the separation bounds them from below
        d0 = min_distance_to_others(pts[:, None, :], np.full((len(T), 1), t0), others, [])
        assert (sep_f <= d0 + 1e-9).all()
        near, _ = fast._near_others(pts[:, None, :], np.full(len(T), t0), T, 0.0, others)
        n_far += len(others) - len(near)
        n_ok += int(ok_f.sum())
        n_bad += int((~ok_f).sum())
    assert n_far > 0 and n_ok > 0 and n_bad > 0, (n_far, n_ok, n_bad)


def test_within_limits_gives_the_reference_verdicts() -> None:
    limits = PlannerParams().limits
    rng = np.random.default_rng(6)
    co, T = _random_segments(rng, 3000, 10.0)
    fast = within_limits(co, T, limits)
    ref = reference_within_limits(co, T, limits)
    assert np.array_equal(fast, ref)
    assert 0 < int(fast.sum()) < len(T)  # both verdicts occur
    assert within_limits(co[:0], T[:0], limits).shape == (0,)


@settings(max_examples=120, deadline=None)
@given(k=st.integers(1, 120), n=st.sampled_from([3, 8, 24, 50]), seed=st.integers(0, 2**32 - 1),
       scale=st.sampled_from([1e-3, 1.0, 100.0]))
def test_within_limits_samples_equal_the_three_operand_form_bit_for_bit(
        k: int, n: int, seed: int, scale: float) -> None:
    rng = np.random.default_rng(seed)
    co = rng.normal(size=(k, 3, 6)) * scale
    T = rng.uniform(0.5, 40.0, k)
    v, a = scaled_limits(co, T, n)
    rv, ra = reference_scaled_limits(co, T, n)
    assert np.array_equal(v, rv) and np.array_equal(a, ra)


def test_clearance_inside_the_grid_equals_the_masked_path_bit_for_bit() -> None:
    # all points inside the grid take the short path; one point outside makes the whole call
    # take the masked one, whose values for the inside points must be the same bits
    space = mission_prep.prepare(_scene(), PlannerParams()).space
    rng = np.random.default_rng(8)
    lo = space.origin_m
    hi = lo + (np.array(space.shape) - 1) * space.voxel_m
    pts = rng.uniform(lo, hi, (5000, 3))
    inside = space.clearance_m(pts)
    outside = hi + 50.0
    both = space.clearance_m(np.vstack([pts, outside[None, :]]))
    assert inside.dtype == both.dtype == np.float64
    assert np.array_equal(inside, both[:-1])
    assert space.clearance_m(pts.reshape(50, 100, 3)).shape == (50, 100)


def test_marginal_gain_memo_equals_a_fresh_state() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    recon, cap = prep.recon, 14.0
    rng = np.random.default_rng(8)
    pitches = np.radians(np.asarray(prep.params.camera.pitch_set_deg, dtype=np.float64))
    for rnd in range(4):
        pos = prep.candidates[rng.choice(len(prep.candidates), 12, replace=False)]
        for p in pos:
            yaw = float(rng.uniform(-math.pi, math.pi))
            memo = [recon.marginal_gain(p, yaw, float(g), cap) for g in pitches]
            twin = recon.copy()  # a copy has no memo: every gain computed afresh
            fresh = []
            for g in pitches:
                twin._gain_memo.clear()
                fresh.append(twin.marginal_gain(p, yaw, float(g), cap))
            assert memo == fresh, (rnd, memo, fresh)
        for p in pos[:4]:  # commits (and a rollback) change the state: the memo must follow
            _, yaw, pitch = recon.best_direction(p)
            recon.commit(p, yaw, pitch)
        if rnd == 2:
            recon.rollback(recon.n_views - 2)
        # the last position again, after the state changed: not the memo's stale values
        again = [recon.marginal_gain(pos[-1], yaw, float(g), cap) for g in pitches]
        twin = recon.copy()
        assert again == [twin.marginal_gain(pos[-1], yaw, float(g), cap) for g in pitches]
