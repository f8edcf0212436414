"""The camera's shortest interval between two photos of one vehicle
(``search.min_capture_interval_s``, 2 s).

- the validity check (planner.yardstick.evaluate.check_plan) and the gate before arming
  (fleet.safety.gate_plan) refuse a plan with two photos of one vehicle 1 s apart, naming the
  vehicle, both times and the interval, also when the plan's own recorded interval was lowered;
- planner.traj.capture_spacing stretches the knot times so that capture knots are an interval
  apart (property test against a direct check);
- a plan of the demo scene (ours, and the oblique baseline) has every vehicle's capture gaps
  >= the interval (and, ours, is valid); the TSP baseline's rest-to-rest legs wait for the
  camera.
"""

from __future__ import annotations

import itertools

import numpy as np
from gate_helpers import squares_plan
from hypothesis import given, settings
from hypothesis import strategies as st
from search_helpers import demo_scene, small_params

from fleet.link import default_fleet
from fleet.params import FlightTolerances
from fleet.safety import gate_plan
from planner.io import Capture, Plan
from planner.params import PlannerParams
from planner.traj import stretched_times
from planner.yardstick import check_plan

LAUNCH = np.array([[0.0, -5.0, 0.0], [20.0, -5.0, 0.0], [40.0, -5.0, 0.0]])
INTERVAL_S = PlannerParams().search.min_capture_interval_s


def _with_early_photo(plan: Plan, vid: str = "uav2", dt_s: float = 1.0) -> tuple[float, float]:
    """Add a photo dt_s after vid's first one, on its trajectory; -> the two times."""
    v = plan.vehicle(vid)
    t0 = float(v.captures[0].t_s)
    t1 = t0 + dt_s
    tr = v.trajectory
    v.captures.insert(1, Capture(t1, tr.position(t1), float(tr.yaw(t1)), -0.5))
    return t0, t1


def _gaps(plan: Plan) -> list[float]:
    return [float(g) for v in plan.vehicles
            for g in np.diff(np.sort([c.t_s for c in v.captures]))]


def test_check_plan_refuses_two_photos_one_second_apart() -> None:
    params = PlannerParams()
    plan = squares_plan(LAUNCH, params)
    assert min(_gaps(plan)) >= INTERVAL_S  # the valid plan's photos are far apart
    assert check_plan(plan, params, None, 0.0) == []
    t0, t1 = _with_early_photo(plan)
    reasons = check_plan(plan, params, None, 0.0)
    assert len(reasons) == 1
    r = reasons[0]
    assert r.startswith("uav2:") and f"{t0:.3f}" in r and f"{t1:.3f}" in r
    assert f"interval {INTERVAL_S:g} s" in r


def test_gate_refuses_it_before_arming_even_when_the_plan_lowers_its_interval() -> None:
    params = PlannerParams()
    lowered = params.model_copy(update={"search": params.search.model_copy(
        update={"min_capture_interval_s": 0.5})})
    plan = squares_plan(LAUNCH, lowered)  # the tampered file claims a 0.5 s camera
    fleet, flight = default_fleet(3), FlightTolerances()
    assert gate_plan(plan, fleet, params, flight, use_scene=False).ok
    _with_early_photo(plan)
    assert check_plan(plan, lowered, None, 0.0) == []  # by its own numbers it would pass
    verdict = gate_plan(plan, fleet, params, flight, use_scene=False)
    assert not verdict.ok
    assert any(r.startswith("uav2:") and "interval 2 s" in r for r in verdict.reasons)


@settings(max_examples=60, deadline=None)
@given(T=st.lists(st.floats(0.2, 4.0), min_size=1, max_size=8),
       mask=st.lists(st.booleans(), min_size=8, max_size=8),
       prev=st.one_of(st.none(), st.floats(0.0, 5.0)))
def test_stretched_times_space_capture_knots_and_never_shorten(T: list[float], mask: list[bool],
                                                               prev: float | None) -> None:
    t_start = 5.0
    t_prev = None if prev is None else t_start - prev
    T0 = np.array(T)
    caps = [k for k in range(1, len(T0) + 1) if mask[k - 1]]
    Tn = stretched_times(T0, caps, t_start, t_prev, INTERVAL_S)
    assert np.all(Tn >= T0 - 1e-12)
    knot_t = t_start + np.concatenate([[0.0], np.cumsum(Tn)])
    times = ([] if t_prev is None else [t_prev]) + [float(knot_t[k]) for k in caps]
    assert all(b - a >= INTERVAL_S for a, b in itertools.pairwise(times))
    if not caps:
        assert np.array_equal(Tn, T0)


def test_demo_plans_keep_the_interval_for_every_method() -> None:
    from planner.baselines import oblique_plan
    from planner.mission import plan_mission

    # 3.5 s: a slow camera, so that most of the search's viewpoints come within it (before the
    # capture spacing, 26 pairs of this plan's photos did), and the default 2 s
    for interval_s in (3.5, INTERVAL_S):
        plan = plan_mission(demo_scene(), small_params(min_capture_interval_s=interval_s), 3,
                            None, 7, None)
        assert plan.metrics["valid"], plan.metrics["reasons"]
        assert sum(len(v.captures) for v in plan.vehicles) > 30
        assert min(_gaps(plan)) >= interval_s - 1e-6
    params = PlannerParams()
    base = oblique_plan(demo_scene(), params, 3)
    assert not [r for r in base.metrics["reasons"] if "camera's interval" in r]
    assert min(_gaps(base)) >= params.search.min_capture_interval_s - 1e-6


def test_tsp_legs_wait_for_the_camera() -> None:
    # views 1 m apart, flown rest to rest (the TSP baseline's legs): about 1.4 s per leg, so
    # the camera (4 s here) is waited for by a hover at each leg's start
    from planner.baselines import Leg
    from planner.baselines.paper import _fly

    limits = PlannerParams().limits
    legs = [Leg(np.array([[k, 0.0, 10.0], [k + 1.0, 0.0, 10.0]]), 0.0, -0.5, [1.0])
            for k in range(4)]
    _, fast = _fly(legs, limits)
    assert min(np.diff([c.t_s for c in fast])) < 2.0  # without the camera's interval
    tr, caps = _fly(legs, limits, 4.0)
    t = np.array([c.t_s for c in caps])
    assert len(t) == 4 and np.all(np.diff(t) >= 4.0)
    for c in caps:  # on the trajectory, at rest at the view
        assert np.linalg.norm(tr.position(c.t_s) - c.pos_enu) < 1e-6
        assert np.linalg.norm(tr.derivative(c.t_s, 1)) < 1e-6
