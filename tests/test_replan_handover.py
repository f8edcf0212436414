"""A re-plan's task that one vehicle cannot serve goes to another (planner.mission.replan_rounds,
planner.mission.balance.hand_over; issue 13 part 3's "balance the vehicles' work").

The box plan re-planned after uav1 drops out at 14 s (splice 18 s), with a coverage goal above
what the two remaining vehicles reach (0.9), so the rounds go on until a budget or "no
progress" ends them. In its last rounds the allocation gives the round's one task to uav3, whose
search finds no path there. Before the hand-over the task was dropped for the round, the next
round gave it to uav3 again, the same search failed the same way, and the re-plan stopped on
"no progress" while uav2 could still serve it. Now, in the same round, the task goes to the other
vehicle, whose search appends steps, and the re-plan does not stop on "no progress".
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from replan_helpers import REPLAN, box_plan, box_prep, drop_inputs

import planner.mission.legs as mission_legs
from planner.mission.replan import replan

DROPPED, T_DROP, T_SPLICE = "uav1", 14.0, 18.0
#: above what uav2 and uav3 reach: the rounds go on
GOAL = 0.9


def test_a_task_whose_search_appends_nothing_goes_to_the_other_vehicle_in_the_same_round(
        monkeypatch: pytest.MonkeyPatch) -> None:
    plan, prep = box_plan(), box_prep()  # planned before the spies are in place
    searches: list[tuple[float, float]] = []  # each re-plan search's task (x, y)
    applied: list[tuple[str, int]] = []  # each search's vehicle and the steps it appended
    search, apply_search = prep.search.search, mission_legs.apply_search

    def search_spy(state: Any, goal_xy: Any, *a: Any, **k: Any) -> Any:
        searches.append((float(goal_xy[0]), float(goal_xy[1])))
        return search(state, goal_xy, *a, **k)

    def apply_spy(tr: Any, res: Any, *a: Any, **k: Any) -> int:
        n = apply_search(tr, res, *a, **k)
        applied.append((tr.vid, n))
        return n

    monkeypatch.setattr(prep.search, "search", search_spy)
    monkeypatch.setattr(mission_legs, "apply_search", apply_spy)
    done, states, kos = drop_inputs(plan, DROPPED, T_DROP, T_SPLICE)
    res = replan(plan, prep, done, states, T_SPLICE, [DROPPED], kos, REPLAN, coverage_full=GOAL)
    assert len(searches) == len(applied) > 0
    runs = list(zip(searches, applied, strict=True))
    failed = [k for k, (_, (_, n)) in enumerate(runs) if n == 0]
    assert failed, "no search appended nothing: the scene no longer shows the case"
    # the next search after a failure is the same task, by the other vehicle, and it serves it
    handed = [(runs[k], runs[k + 1]) for k in failed if k + 1 < len(runs)
              and np.allclose(runs[k + 1][0], runs[k][0])
              and runs[k + 1][1][0] != runs[k][1][0]]
    assert handed, runs
    assert any(n > 0 for _, (_, (_, n)) in handed), handed
    assert res.stop_reason != "no progress", (res.stop_reason, runs)
