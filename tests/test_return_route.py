"""The return home's last-resort route (planner.mission.legs.return_home): over a dropped
vehicle's keep-out column that stands between a vehicle and its start point.

On the re-plan fixture (tests/replan_helpers.py) uav1, at (10, 4, 11) after its new work, had
uav2's column (at (2.1, -2.5), up to 18.2 m) on the straight way to its start point at
(-18, -18, 10). The route over the top flew exactly the planned separation (8 m) above the
column, where the safety test's sampled bound read 7.8 m: every route was refused and the
re-plan failed ("no safe return leg"). The top route now flies a slack above it
(SafetyParams.return_top_slack_m, 1 m) over the others' guaranteed boxes and the columns.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from replan_helpers import box_prep

from planner.mission import Track, return_home
from planner.search import Keepout

START_ENU = np.array([-18.0, -18.0, 10.0])
COLUMN = Keepout(xy=np.array([2.10993316, -2.51536817]), z_low_m=-1.0,
                 z_high_m=18.164899745103863)


def _track(pos_enu: list[float]) -> Track:
    return Track(vid="uav1", launch=np.array([-18.0, -18.0, 0.0]), start=START_ENU.copy(),
                 pos=np.array(pos_enu), vel=np.zeros(3), t_end=40.0)


@pytest.mark.parametrize("pos_enu", [[10.0, 4.0, 11.0], [12.0, 6.0, 12.0]])
def test_a_column_in_the_way_home_is_flown_over_at_the_planned_separation(
        pos_enu: list[float]) -> None:
    prep = box_prep()
    need = prep.params.safety.planned_separation_m
    tr = _track(pos_enu)
    # the column stands on the straight way home
    line = np.linspace(tr.pos, START_ENU, 200)
    assert float(COLUMN.distance(line).min()) < need
    return_home(tr, [], [COLUMN], prep)
    tl = tr.timeline()
    pos = tl.positions(np.arange(40.0, tl.end_s, 0.02))
    assert float(COLUMN.distance(pos).min()) >= need - 1e-6
    assert np.linalg.norm(pos[-1] - START_ENU) < 1e-6

