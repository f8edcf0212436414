"""Separation (eq. 12) exact vs dense sampling; clearance lower bound vs reference."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from traj_helpers import random_traj

from planner.mission import (
    min_clearance,
    min_separation,
    min_separation_fleet,
    reference_min_clearance,
    reference_min_separation,
)
from planner.traj import hold, min_jerk_through


def test_head_on_crossing_exact_minimum() -> None:
    # a flies east along y = 0, b flies north along x = 10 at z + 3: they pass 3 m apart
    a = min_jerk_through([[0, 0, 10], [20, 0, 10]], [0.0, 10.0])
    b = min_jerk_through([[10, -10, 13], [10, 10, 13]], [0.0, 10.0])
    r = min_separation(a, b)
    assert r.d_min_m == pytest.approx(3.0, abs=1e-9)
    assert r.t_s == pytest.approx(5.0, abs=1e-6)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sa=st.integers(0, 10_000), sb=st.integers(0, 10_000), n=st.integers(2, 6))
def test_property_exact_matches_dense_reference(sa: int, sb: int, n: int) -> None:
    a = random_traj(sa, n=n)
    b = random_traj(sb, n=n + 1)
    fast = min_separation(a, b)
    ref = reference_min_separation(a, b, dt_s=0.002)
    # exact can only be lower than (or equal to) any sample, and a sampled minimum is within
    # v_rel_max * dt / 2 of the true one
    vrel = a.max_speed_mps() + b.max_speed_mps()
    assert fast.d_min_m <= ref.d_min_m + 1e-9
    assert fast.d_min_m >= ref.d_min_m - vrel * 0.002 / 2 - 1e-9
    # and its time is where that distance actually occurs
    d_at = float(np.linalg.norm(a.position(fast.t_s) - b.position(fast.t_s)))
    assert d_at == pytest.approx(fast.d_min_m, abs=1e-7)


def test_after_end_hold_and_ignore() -> None:
    # a parks at (0, 0, 10) at t = 5; b passes through that point at t = 15
    a = min_jerk_through([[20, 0, 10], [0, 0, 10]], [0.0, 5.0])
    b = min_jerk_through([[0, -30, 10], [0, 30, 10]], [0.0, 30.0])
    held = min_separation(a, b)
    assert held.d_min_m == pytest.approx(0.0, abs=1e-6) and held.t_s == pytest.approx(15.0)
    ignored = min_separation(a, b, after_end="ignore")
    assert ignored.d_min_m > 10.0
    assert reference_min_separation(a, b, 0.01).d_min_m == pytest.approx(0.0, abs=1e-3)
    with pytest.raises(ValueError, match="after_end"):
        min_separation(a, b, after_end="later")  # type: ignore[arg-type]


def test_window_restricts_time() -> None:
    a = min_jerk_through([[0, 0, 10], [20, 0, 10]], [0.0, 10.0])
    b = min_jerk_through([[10, -10, 13], [10, 10, 13]], [0.0, 10.0])
    late = min_separation(a, b, t_start_s=8.0)
    assert late.t_s >= 8.0 and late.d_min_m > 3.0
    empty = min_separation(a, b, t_start_s=50.0)
    assert math.isinf(empty.d_min_m)


def test_tangency_double_root_is_found() -> None:
    # relative motion exactly grazes: d(t) has a double root of its derivative
    a = hold([0.0, 0.0, 10.0], 0.0, 20.0)
    b = min_jerk_through([[-10, 5, 10], [10, 5, 10]], [0.0, 20.0])
    r = min_separation(a, b)
    assert r.d_min_m == pytest.approx(5.0, abs=1e-9)


def test_fleet_minimum() -> None:
    trajs = [random_traj(s, n=4) for s in (1, 2, 3)]
    d, t, i, j = min_separation_fleet(trajs)
    pair = min_separation(trajs[i], trajs[j])
    assert d == pair.d_min_m and t == pair.t_s
    assert math.isinf(min_separation_fleet(trajs[:1])[0])


def _box_clearance(points: np.ndarray) -> np.ndarray:
    """Exact distance to an axis-aligned box [0,10]x[0,10]x[0,20] (negative inside)."""
    lo, hi = np.array([0.0, 0.0, 0.0]), np.array([10.0, 10.0, 20.0])
    q = np.maximum(lo - points, points - hi)
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=-1)
    inside = np.minimum(np.max(q, axis=-1), 0.0)
    return outside + inside


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_clearance_is_a_lower_bound_within_margin(seed: int) -> None:
    rng = np.random.default_rng(seed)
    wp = rng.uniform([-20, -20, 5], [30, 30, 30], (6, 3))
    tr = min_jerk_through(wp)
    fast = min_clearance(tr, _box_clearance, error_bound_m=0.05, resolution_m=0.2)
    ref = reference_min_clearance(tr, _box_clearance, dt_s=0.002)
    assert fast.d_min_m <= ref.d_min_m - 0.05 + 1e-9  # never optimistic
    assert fast.d_min_m >= ref.d_min_m - 0.05 - 0.1 - 1e-6  # margin <= resolution / 2


def test_clearance_checks_its_function() -> None:
    tr = min_jerk_through([[0, 0, 10], [5, 0, 10]])
    with pytest.raises(ValueError, match="shape"):
        min_clearance(tr, lambda p: np.zeros(3))
    r = min_clearance(hold([0, 0, 30.0], 0.0, 5.0), _box_clearance)
    assert r.d_min_m == pytest.approx(10.0)


def test_bernstein_bound_never_exceeds_the_polynomial_minimum() -> None:
    from planner.mission.separation import _MONO_TO_BERN
    from planner.traj import poly_max_unit

    rng = np.random.default_rng(9)
    c = rng.normal(size=(200, 11)) * rng.uniform(0.1, 100, (200, 1))
    lower = np.min(c @ _MONO_TO_BERN, axis=1)
    true_min = -poly_max_unit(-c)[0]
    s = np.linspace(0, 1, 20001)
    sampled = np.min(np.polynomial.polynomial.polyval(s, c.T), axis=1)
    assert np.all(lower <= true_min + 1e-9)
    assert np.allclose(true_min, sampled, rtol=1e-6, atol=1e-6)
    assert np.all(true_min <= sampled + 1e-9)
