"""planner.traj.refit (smoothing, re-timing, mid-segment captures, refit limits) and
search_support.hover_safe, on hand-made cases and the demo plan."""

from __future__ import annotations

import math

import numpy as np
from search_helpers import demo_plan

from planner.params import PlannerParams, VehicleLimits
from planner.search import Timeline, hover_safe
from planner.traj import (
    hold,
    min_jerk_through,
    price_time,
    reference_jerk_energy,
    refit_limits,
    smooth_knots,
)


def _zigzag(n: int = 9, step: float = 8.0, amp: float = 3.0) -> np.ndarray:
    x = np.arange(n) * step
    y = np.where(np.arange(n) % 2 == 0, 0.0, amp)
    return np.column_stack([x, y, np.full(n, 20.0)])


def test_smoothing_keeps_the_ends_and_the_shift_bound_and_lowers_the_zigzag():
    p = _zigzag()
    q = smooth_knots(p, 6, 1.0)
    assert np.allclose(q[0], p[0]) and np.allclose(q[-1], p[-1])
    assert np.linalg.norm(q - p, axis=1).max() <= 1.0 + 1e-9
    # the alternating lateral offsets shrink
    assert np.ptp(q[1:-1, 1]) < np.ptp(p[1:-1, 1])
    assert np.array_equal(smooth_knots(p, 0, 1.0), p)


def test_price_time_lowers_energy_plus_time_and_keeps_the_limits():
    lim = VehicleLimits()
    p = _zigzag()
    v0 = np.array([3.0, 0.0, 0.0])
    fit = min_jerk_through(p, None, v0, np.zeros(3), None, (0, 0, 0), lim)
    rho = 0.02 * reference_jerk_energy(lim)
    out = price_time(fit, p, np.zeros(len(p)), v0, rho, 3.0, lim)

    def cost(t: object) -> float:
        return float(t.jerk_energy() + rho * t.duration_s)  # type: ignore[attr-defined]

    assert cost(out) <= cost(fit) + 1e-9
    assert out.check_limits(lim) == []
    assert out.jerk_energy() < fit.jerk_energy()
    assert np.allclose(out.position(out.knot_times_s()), p, atol=1e-6)  # same waypoints
    assert np.allclose(out.derivative(out.start_s, 1), v0, atol=1e-6)  # same start state
    assert float(np.max(out.T_s / fit.T_s)) <= 3.0 + 1e-9
    # no price: unchanged
    assert price_time(fit, p, np.zeros(len(p)), v0, 0.0, 3.0, lim) is fit


def test_refit_limits_never_below_the_start_velocity():
    params = PlannerParams()
    f = params.search.refit_speed_fraction
    lim = refit_limits(params)
    assert math.isclose(lim.v_xy_mps, f * params.limits.v_xy_mps)
    fast = refit_limits(params, np.array([params.limits.v_xy_mps * 0.95, 0.0, 0.0]))
    assert fast.v_xy_mps >= 0.95 * params.limits.v_xy_mps
    assert fast.v_xy_mps <= params.limits.v_xy_mps


def test_hover_safe_sees_a_vehicle_that_passes_the_stop_point_later():
    lim = VehicleLimits()
    # the other vehicle flies along x through (20, 0, 20) at 4 m/s, arriving there at t = 5 s
    c = np.zeros((1, 3, 6))
    c[0, :, 0] = [0.0, 0.0, 20.0]
    c[0, 0, 1] = 4.0
    tl = Timeline(np.array([0.0]), np.array([10.0]), c)
    assert not hover_safe(np.array([20.0, 0.0, 20.0]), np.zeros(3), 0.0, [tl], lim, 8.0)
    assert hover_safe(np.array([20.0, 30.0, 20.0]), np.zeros(3), 0.0, [tl], lim, 8.0)
    # after the other's pass the point is free, but it then hovers at its end (40, 0, 20)
    assert hover_safe(np.array([20.0, 0.0, 20.0]), np.zeros(3), 10.0, [tl], lim, 8.0)
    assert not hover_safe(np.array([40.0, 5.0, 20.0]), np.zeros(3), 10.0, [tl], lim, 8.0)
    # a moving vehicle is judged at the point where it comes to rest
    h = hold(np.array([0.0, 30.0, 20.0]), 0.0, 100.0)
    tl2 = Timeline(np.asarray(h.t0_s), np.asarray(h.T_s), np.asarray(h.coeffs)[:, :3])
    assert not hover_safe(np.array([0.0, 22.0, 20.0]), np.array([0.0, 4.0, 0.0]), 0.0, [tl2],
                          lim, 8.0)


def test_demo_plan_captures_keep_the_camera_interval_and_lie_on_the_trajectory():
    plan = demo_plan()
    sp = plan.planner_params().search
    n_mid = 0
    for v in plan.vehicles:
        t = np.array([c.t_s for c in v.captures])
        assert np.all(np.diff(t) > 0)
        knots = set(np.round(v.trajectory.knot_times_s(), 6))
        mids = [c for c in v.captures if round(c.t_s, 6) not in knots]
        n_mid += len(mids)
        for c in mids:
            # a mid-segment capture is min_capture_interval_s from its neighbours
            d = np.abs(t - c.t_s)
            assert np.sort(d)[1] >= sp.min_capture_interval_s - 1e-6
            assert np.linalg.norm(v.trajectory.position(c.t_s) - c.pos_enu) < 1e-6
    assert n_mid > 0
