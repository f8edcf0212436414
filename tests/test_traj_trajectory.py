"""Quintic trajectories: interpolation, continuity, min-jerk optimality, limits, energy, yaw."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from traj_helpers import random_traj, random_waypoints, waypoint_lists, yaw_value

from planner.frames import wrap_angle_rad
from planner.params import VehicleLimits
from planner.traj import (
    PiecewiseQuintic,
    TrajectoryLimitError,
    concatenate,
    deriv_coeffs,
    extend,
    hermite_matrix,
    hold,
    jerk_gram,
    knot_energy_matrix,
    min_jerk_through,
    normalised_energy,
    polyval,
    reference_jerk_energy,
    unwrap_yaw,
    with_yaw,
    yaw_profile,
)

LIM = VehicleLimits()


def junction_jumps(tr: PiecewiseQuintic, order: int) -> np.ndarray:
    """|left - right| of the order-th derivative at every interior knot, (m-1, 4)."""
    C, T = tr.coeffs, tr.T_s
    left = polyval(deriv_coeffs(C[:-1], order), T[:-1, None])
    right = deriv_coeffs(C[1:], order)[..., 0]
    return np.abs(left - right)


def test_hermite_matrix_reproduces_end_states() -> None:
    rng = np.random.default_rng(0)
    T = rng.uniform(0.3, 9.0, 5)
    z = rng.normal(size=(5, 6))
    c = np.einsum("mij,mj->mi", hermite_matrix(T), z)
    for k in range(3):
        assert np.allclose(polyval(deriv_coeffs(c, k), np.zeros(5)), z[:, k])
        assert np.allclose(polyval(deriv_coeffs(c, k), T), z[:, 3 + k])
    h = np.einsum("mji,mjk,mkl->mil", hermite_matrix(T), jerk_gram(T), hermite_matrix(T))
    assert np.allclose(knot_energy_matrix(T), h, rtol=1e-10, atol=1e-12)


def test_through_waypoints_c2_rest_to_rest_and_yaw() -> None:
    wp = np.array([[0, 0, 10], [20, 0, 12], [20, 20, 15], [0, 20, 10], [0, 0, 10]], float)
    yaw = np.array([0.0, 1.5, 3.0, -2.0, 0.3])
    tr = min_jerk_through(wp, yaw_rad=yaw, limits=LIM)
    kt = tr.knot_times_s()
    assert tr.start_s == 0.0 and tr.n_segments == 4
    assert np.allclose(tr.position(kt), wp, atol=1e-9)
    assert np.allclose(wrap_angle_rad(tr.yaw(kt) - yaw), 0.0, atol=1e-9)
    for k in range(3):
        assert np.max(junction_jumps(tr, k)) < 1e-8, k
    # minimum jerk with free interior states: also C3 and C4 at interior knots
    for k in (3, 4):
        assert np.max(junction_jumps(tr, k)) < 1e-6, k
    for t in (0.0, tr.duration_s):
        assert np.allclose(tr.derivative(t, 1), 0.0, atol=1e-9)
        assert np.allclose(tr.derivative(t, 2), 0.0, atol=1e-9)
        assert abs(float(tr.yaw(t, 1))) < 1e-9
    assert tr.check_limits(LIM) == []


def test_min_jerk_is_optimal_for_fixed_times() -> None:
    rng = np.random.default_rng(3)
    wp = random_waypoints(rng, 6)
    tk = np.concatenate([[0.0], np.cumsum(rng.uniform(2, 6, 5))])
    best = min_jerk_through(wp, tk).jerk_energy()
    knots = min_jerk_through(wp, tk)
    interior = np.array([0, 1, 1, 1, 1, 0], dtype=float)[:, None]
    T = np.diff(tk)
    for _ in range(20):
        # any other C2 spline through the same points at the same times has more jerk
        v = knots.derivative(tk, 1) + rng.normal(0, 0.3, (6, 3)) * interior
        a = knots.derivative(tk, 2) + rng.normal(0, 0.3, (6, 3)) * interior
        z = np.stack([wp[:-1], v[:-1], a[:-1], wp[1:], v[1:], a[1:]], axis=1)  # (m, 6, 3)
        full = np.zeros((5, 4, 6))
        full[:, :3] = np.einsum("mij,mjr->mri", hermite_matrix(T), z)
        other = PiecewiseQuintic(tk[:-1], T, full)
        assert other.jerk_energy() >= best - 1e-9


def test_closed_form_energy_equals_numerical_integration() -> None:
    from scipy.integrate import quad

    tr = random_traj(5, n=6)
    num = 0.0
    for t0, T in zip(tr.t0_s, tr.T_s, strict=True):
        num += quad(lambda t: float(np.sum(tr.derivative(t, 3) ** 2)), t0, t0 + T,
                    epsabs=1e-12, epsrel=1e-11, limit=200)[0]
    assert tr.jerk_energy() == pytest.approx(num, rel=1e-8)


def test_reference_energy_is_a_rest_to_rest_10m_move_at_the_limits() -> None:
    d, lim = 10.0, LIM
    T = max(1.875 * d / lim.v_xy_mps, math.sqrt(5.773502691896258 * d / lim.a_max_mps2))
    tr = min_jerk_through([[0, 0, 10], [d, 0, 10]], [0.0, T])
    assert reference_jerk_energy(lim) == pytest.approx(tr.jerk_energy(), rel=1e-12)
    assert tr.max_accel_mps2() == pytest.approx(lim.a_max_mps2, rel=1e-6)  # accel-bound here
    allocated = min_jerk_through([[0, 0, 10], [d, 0, 10]], limits=lim)
    assert 0.5 < normalised_energy(allocated, lim) <= 1.0


def test_exact_maxima_match_dense_sampling_and_length() -> None:
    tr = random_traj(11, n=10)
    t = np.linspace(0, tr.duration_s, 400001)
    v = tr.derivative(t, 1)
    a = tr.derivative(t, 2)
    for exact, sampled in (
        (tr.max_speed_mps(), np.max(np.linalg.norm(v, axis=1))),
        (tr.max_horizontal_speed_mps(), np.max(np.hypot(v[:, 0], v[:, 1]))),
        (tr.max_accel_mps2(), np.max(np.linalg.norm(a, axis=1))),
        (tr.max_vertical_speeds()[0], np.max(v[:, 2])),
        (tr.max_vertical_speeds()[1], np.max(-v[:, 2])),
        (tr.max_yaw_rate_dps(), np.degrees(np.max(np.abs(tr.yaw(t, 1))))),
    ):
        assert exact >= sampled - 1e-9
        assert exact == pytest.approx(sampled, rel=1e-6, abs=1e-9)
    poly = float(np.sum(np.linalg.norm(np.diff(tr.position(t), axis=0), axis=1)))
    assert tr.length_m() == pytest.approx(poly, rel=1e-6)


@pytest.mark.parametrize("case", ["climb", "descent", "spin", "long", "zigzag"])
def test_limits_hold_after_time_allocation(case: str) -> None:
    wp = {
        "climb": [[0, 0, 2], [0, 0, 60], [5, 0, 61]],
        "descent": [[0, 0, 60], [3, 0, 5], [3, 3, 2]],
        "spin": [[0, 0, 10], [0.5, 0, 10], [1.0, 0, 10]],
        "long": [[0, 0, 10], [400, 0, 10], [400, 300, 40]],
        "zigzag": [[0, 0, 10], [5, 5, 10], [0, 10, 10], [5, 15, 10], [0, 20, 10], [5, 25, 10]],
    }[case]
    yaw = {"spin": [0.0, 3.0, -0.5]}.get(case)
    tr = min_jerk_through(wp, yaw_rad=yaw, limits=LIM)
    assert tr.check_limits(LIM) == []
    assert np.allclose(tr.position(tr.knot_times_s()), wp, atol=1e-8)
    if case == "long":  # time allocation should not be absurdly slow: near the speed limit
        assert tr.max_horizontal_speed_mps() > 0.85 * LIM.v_xy_mps
    if case == "spin":
        assert tr.max_yaw_rate_dps() > 0.8 * LIM.yaw_rate_dps


def test_tighter_limits_are_respected() -> None:
    lim = VehicleLimits(v_xy_mps=2.0, v_up_mps=0.5, v_down_mps=0.3, a_max_mps2=0.5,
                        yaw_rate_dps=10.0)
    tr = random_traj(2, n=8)
    wp = tr.position(tr.knot_times_s())
    slow = min_jerk_through(wp, yaw_rad=tr.yaw(tr.knot_times_s()), limits=lim)
    assert slow.check_limits(lim) == []
    assert slow.duration_s > tr.duration_s


def test_extend_keeps_prefix_and_c2_at_junction() -> None:
    base = random_traj(7, n=5)
    new_wp = np.array([[30.0, 10.0, 18.0], [40.0, 25.0, 22.0]])
    ext = extend(base, new_wp, yaw_rad=[0.5, 2.8], limits=LIM)
    m = base.n_segments
    assert ext.n_segments == m + 2
    assert np.array_equal(ext.coeffs[:m], base.coeffs) and np.array_equal(ext.T_s[:m], base.T_s)
    for k in range(3):
        assert np.max(junction_jumps(ext, k)) < 1e-8
    kt = ext.knot_times_s()
    assert np.allclose(ext.position(kt[-2:]), new_wp, atol=1e-9)
    assert np.allclose(wrap_angle_rad(ext.yaw(kt[-2:]) - [0.5, 2.8]), 0, atol=1e-9)
    assert ext.check_limits(LIM) == []
    assert np.allclose(ext.derivative(ext.duration_s - 1e-12, 2), 0.0, atol=1e-6)  # a_end = 0
    stop = extend(ext, [[45.0, 30.0, 22.0]], v_end=(0, 0, 0), limits=LIM)
    assert np.allclose(stop.end_state().vel_enu, 0.0, atol=1e-9)


def test_extend_resolve_last_keeps_old_waypoints() -> None:
    base = random_traj(8, n=6)
    kt = base.knot_times_s()
    ext = extend(base, [[10.0, 10.0, 20.0]], resolve_last=2, limits=LIM)
    assert ext.n_segments == base.n_segments + 1
    assert np.array_equal(ext.coeffs[:-3], base.coeffs[:-2])
    old = base.position(kt[-2:])
    assert np.allclose(ext.position(ext.knot_times_s()[-3:-1]), old, atol=1e-9)
    for k in range(3):
        assert np.max(junction_jumps(ext, k)) < 1e-8
    assert ext.check_limits(LIM) == []


def test_evaluation_is_vectorised_and_holds_outside() -> None:
    tr = random_traj(1, n=4)
    t = np.linspace(-1, tr.duration_s + 5, 24).reshape(2, 3, 4)
    assert tr.position(t).shape == (2, 3, 4, 3)
    assert tr.derivative(t, 7).shape == (2, 3, 4, 3)
    assert np.all(tr.derivative(t, 6) == 0.0)
    assert tr.yaw(t).shape == (2, 3, 4)
    end = tr.position(tr.duration_s)
    assert np.allclose(tr.position(tr.duration_s + 100.0), end)
    assert np.all(tr.derivative(tr.duration_s + 1.0, 1) == 0.0)
    assert np.allclose(tr.position(-3.0), tr.position(0.0))
    assert float(tr.yaw(tr.duration_s + 3)) == pytest.approx(float(tr.yaw(tr.duration_s)))


def test_dict_round_trip_and_errors() -> None:
    tr = random_traj(4, n=5)
    back = PiecewiseQuintic.from_dict(tr.to_dict())
    assert np.array_equal(back.coeffs, tr.coeffs) and np.array_equal(back.t0_s, tr.t0_s)
    d = tr.to_dict()
    d["segments"][2]["y"] = d["segments"][2]["y"][:5]
    with pytest.raises(ValueError, match="segment 2: 'y'"):
        PiecewiseQuintic.from_dict(d)
    d = tr.to_dict()
    d["segments"][1]["t0"] += 0.5
    with pytest.raises(ValueError, match="contiguous"):
        PiecewiseQuintic.from_dict(d)
    d = tr.to_dict()
    d["segments"][0]["T"] = -1.0
    with pytest.raises(ValueError, match="> 0"):
        PiecewiseQuintic.from_dict(d)
    with pytest.raises(ValueError, match="non-finite"):
        PiecewiseQuintic([0.0], [1.0], np.full((1, 4, 6), np.nan))


def test_pickle_round_trip_stays_read_only() -> None:
    import pickle

    tr = random_traj(3, n=4)
    back = pickle.loads(pickle.dumps(tr))
    assert np.array_equal(back.coeffs, tr.coeffs) and back.duration_s == tr.duration_s
    assert not back.coeffs.flags.writeable
    with pytest.raises(ValueError):
        tr.coeffs[0, 0, 0] = 1.0
    assert "segments" in repr(tr)


def test_composition_helpers() -> None:
    a = random_traj(1, n=3)
    end = a.end_state()
    b = hold(end.pos_enu, end.yaw_rad, 4.0)
    ab = concatenate([a, b])
    assert ab.duration_s == pytest.approx(a.duration_s + 4.0)
    assert np.max(junction_jumps(ab, 0)) < 1e-9 and np.max(junction_jumps(ab, 1)) < 1e-9
    assert ab.jerk_energy() == pytest.approx(a.jerk_energy())
    kt = a.knot_times_s()
    yc = yaw_profile(kt, [0.0, 1.0, 2.0])
    ay = with_yaw(a, yc)
    assert np.allclose(ay.yaw(kt), [0, 1, 2])
    assert np.array_equal(ay.coeffs[:, :3], a.coeffs[:, :3])
    # steady headings: rest-to-rest turns, exact peak rate 1.875 |dyaw| / T, NaN = hold
    ys = yaw_profile(kt, [0.0, np.nan, 3.0], steady_at_knots=True)
    st_ = with_yaw(a, ys)
    assert np.allclose(st_.yaw(kt), [0, 0, 3]) and np.allclose(st_.yaw(kt, 1), 0, atol=1e-12)
    assert st_.max_yaw_rate_dps() == pytest.approx(
        math.degrees(1.875 * 3.0 / a.T_s[1]), rel=1e-9)
    assert np.max(junction_jumps(st_, 2)[:, 3]) < 1e-12


def test_bad_input_gives_clear_errors() -> None:
    with pytest.raises(ValueError, match="at least 2"):
        min_jerk_through([[0, 0, 10]])
    with pytest.raises(ValueError, match=r"\(n, 3\)"):
        min_jerk_through([[0, 0], [1, 1]])
    with pytest.raises(ValueError, match="strictly increasing"):
        min_jerk_through([[0, 0, 10], [5, 0, 10]], [0.0, 0.0])
    with pytest.raises(TrajectoryLimitError, match="start state"):
        min_jerk_through([[0, 0, 10], [50, 0, 10]], v0=(20, 0, 0), limits=LIM)
    assert unwrap_yaw([3.0, -3.0, np.nan, 3.0]).tolist()[:2] == pytest.approx(
        [3.0, 2 * np.pi - 3.0])


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wps=waypoint_lists, yaws=st.lists(yaw_value, min_size=7, max_size=7),
       free_end=st.booleans())
def test_property_trajectory_invariants(wps: list[tuple[float, float, float]],
                                        yaws: list[float], free_end: bool) -> None:
    wp = np.array(wps)
    y = np.array(yaws[: len(wp)])
    tr = min_jerk_through(wp, yaw_rad=y, v_end=None if free_end else (0, 0, 0), limits=LIM)
    kt = tr.knot_times_s()
    assert np.allclose(tr.position(kt), wp, atol=1e-7)
    assert np.allclose(wrap_angle_rad(tr.yaw(kt) - y), 0.0, atol=1e-7)
    if tr.n_segments > 1:
        for k, tol in ((0, 1e-7), (1, 1e-6), (2, 1e-5)):
            assert np.max(junction_jumps(tr, k)) < tol
    assert tr.check_limits(LIM, rtol=1e-6) == []
    assert np.all(tr.T_s >= LIM.min_segment_s * 0.5 - 1e-12)


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(wps=waypoint_lists, new=waypoint_lists, yaws=st.lists(yaw_value, min_size=7, max_size=7),
       resolve=st.integers(0, 2), moving=st.booleans())
def test_property_extension_invariants(wps: list[tuple[float, float, float]],
                                       new: list[tuple[float, float, float]],
                                       yaws: list[float], resolve: int, moving: bool) -> None:
    base = min_jerk_through(np.array(wps), v_end=None if moving else (0, 0, 0), limits=LIM)
    nw = np.array(new)
    y = np.array(yaws[: len(nw)])
    try:
        ext = extend(base, nw, yaw_rad=y, limits=LIM, resolve_last=resolve)
    except TrajectoryLimitError:
        # only a moving junction can be impossible (e.g. climbing at 1.5 m/s, then a target below:
        # a quintic reversal from that state descends faster than 1 m/s however long it takes);
        # from rest, stretching time always brings every ratio to zero
        keep = base.n_segments - min(resolve, base.n_segments - 1)
        junction = base.truncate_segments(keep).end_state()
        assert np.linalg.norm(junction.vel_enu) > 0.5
        return
    kt = ext.knot_times_s()
    assert np.allclose(ext.position(kt[-len(nw):]), nw, atol=1e-7)
    assert np.allclose(wrap_angle_rad(ext.yaw(kt[-len(nw):]) - y), 0.0, atol=1e-7)
    for k, tol in ((0, 1e-7), (1, 1e-6), (2, 1e-5)):
        assert np.max(junction_jumps(ext, k)) < tol
    assert ext.check_limits(LIM, rtol=1e-6) == []
    keep = base.n_segments - min(resolve, base.n_segments - 1)
    assert np.array_equal(ext.coeffs[:keep], base.coeffs[:keep])
