"""Work stealing's guards (planner.mission.balance.steal_task, steal_rule):

- a thief does not take back a task it failed and handed over in the same round (before, on the
  small GSD scene of tests/test_plan_gain_gsd.py with ``steal_lag_s`` 120, the idle vehicle
  failed a task, handed it over, stole it back and failed it again, 179 times in one round,
  until the planning work budget ended the plan at 82.7 % of its 92 % target);
- with a lag, a vehicle steals only from one whose plan ends more than the lag after its own;
- which rule a scene gets: none with work_stealing False, any earlier vehicle with True or on a
  tall scene, ``steal_lag_s`` / ``steal_unallocated`` on a flat scene with work_stealing None;
- the small GSD scene (one task per round, which the allocation gives to the same vehicle round
  after round: 772 / 86 s per vehicle without stealing) planned with stealing: both vehicles
  busy (the shorter mission at least half the longer), the coverage target reached.
"""

from __future__ import annotations

import numpy as np
from scene_helpers import box_scene

from planner.mission import plan_mission, steal_rule, steal_task
from planner.params import PlannerParams, SearchParams

TASKS = np.array([[0.0, 0.0, 10.0], [30.0, 0.0, 10.0], [60.0, 0.0, 10.0]])
POS = np.array([[0.0, 0.0, 12.0], [30.0, 0.0, 12.0]])


def test_a_thief_does_not_take_back_the_task_it_failed_this_round() -> None:
    queues: list[list[int]] = [[], [0]]  # uav1 failed task 0 and handed it over to uav2
    assert steal_task(queues, [50.0, 120.0], POS, TASKS, tried={0: {0}}) is None
    assert queues == [[], [0]]
    queues = [[], [0, 1]]  # another task of uav2's it may take: the nearest it has not tried
    assert steal_task(queues, [50.0, 120.0], POS, TASKS, tried={0: {0}}) == 0
    assert queues == [[1], [0]]
    queues = [[], [0]]  # tried by uav2 only (it handed it back): uav1 may take it
    assert steal_task(queues, [50.0, 120.0], POS, TASKS, tried={0: {1}}) == 0


def test_with_a_lag_only_a_vehicle_far_enough_behind_steals() -> None:
    queues: list[list[int]] = [[], [1, 2]]
    assert steal_task(queues, [100.0, 150.0], POS, TASKS, min_lag_s=60.0) is None
    assert queues == [[], [1, 2]]
    assert steal_task(queues, [80.0, 150.0], POS, TASKS, min_lag_s=60.0) == 0
    assert queues == [[1], [2]]  # the nearest of the donor's tasks to uav1's end


def test_the_rule_each_setting_gives() -> None:
    sp = SearchParams()
    assert sp.work_stealing is None and sp.steal_lag_s is None
    assert steal_rule(sp, tall=False) is None and steal_rule(sp, tall=True) == (0.0, False)
    lag = sp.model_copy(update={"steal_lag_s": 45.0})
    assert steal_rule(lag, tall=False) == (45.0, False)
    assert steal_rule(lag, tall=True) == (0.0, False)
    idle = sp.model_copy(update={"steal_unallocated": True})
    assert steal_rule(idle, tall=False) == (0.0, True)
    assert steal_rule(idle.model_copy(update={"steal_lag_s": 45.0}), tall=False) == (45.0, True)
    on = lag.model_copy(update={"work_stealing": True})
    assert steal_rule(on, tall=False) == (0.0, False)
    off = idle.model_copy(update={"work_stealing": False})
    assert steal_rule(off, tall=False) is None and steal_rule(off, tall=True) is None


def test_the_small_gsd_scene_planned_with_stealing_keeps_both_vehicles_busy() -> None:
    p = PlannerParams()
    params = p.model_copy(update={  # tests/test_plan_gain_gsd.py's small scene and settings
        "search": p.search.model_copy(update={"prune_captures": False,
                                              "capture_gain_gsd_factor": 1.0,
                                              "work_stealing": True}),
        "allocation": p.allocation.model_copy(update={"iterations": 30})})
    scene = box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))
    launch = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
    plan = plan_mission(scene, params, 2, launch, 4)
    times = [v.trajectory.duration_s for v in plan.vehicles]
    assert min(times) >= 0.5 * max(times), times
    assert plan.completion is not None and plan.completion.complete, plan.completion
