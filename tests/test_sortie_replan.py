"""Re-splitting the remaining sorties after a dropout (issue 14; planner.mission.sortie_replan).

A three-vehicle looped mission split for a battery into two sorties loses one vehicle during a
sortie; the pure re-split gives its unflown captures to the others' later sorties (appending
sorties when needed). Hypothesis over the vehicle, the sortie and the drop time: every task is
assigned once (or reported unreachable), every capture of the dropped vehicle from the drop on
is flown once at its planned pose, every re-planned sortie fits the usable battery with the
reserve (climb and landing included), starts and ends at rest at each vehicle's start point
above its launch point, keeps d_safe between the vehicles and is a valid plan; the flown
sorties are unchanged and the plan file keeps the re-plan (a file without it reads as before).
"""

from __future__ import annotations

import sys
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

sys.path.insert(0, str(Path(__file__).parent))
from sortie_helpers import WIDE, open_sky_context, split_wide

from planner.energy import EnergyParams, trajectory_energy_wh
from planner.errors import PlanningError
from planner.io import read_plan, write_plan
from planner.mission import ground_wh, min_separation, replan_sorties
from planner.yardstick import check_plan


@pytest.fixture(scope="module")
def split3():
    out, params = split_wide()
    assert out.sorties is not None and len(out.sorties) == 2
    return out, params


def _check_invariants(plan, res, dropped: str, k: int, from_s: float, params) -> None:
    ep = EnergyParams()
    out = res.plan
    assert out.sorties[:k] == plan.sorties[:k]  # flown: unchanged
    leaves = [t for t in res.tasks if t.index not in res.split]
    assert sorted([*res.assigned, *res.unreachable]) == sorted(t.index for t in leaves)
    assert not set(res.assigned) & set(res.unreachable)
    lost = [c for c in plan.vehicle(dropped).captures if c.t_s >= from_s]
    assert sum(len(t.captures) for t in leaves) == len(lost)
    got = []
    for s in out.sorties[k:]:
        assert s.replan is not None and s.replan["dropped"] == dropped
        assert dropped not in [v.id for v in s.vehicles]
        for v in s.vehicles:
            h = float(v.trajectory.position(0.0)[2] - v.launch_enu[2])
            wh = ground_wh(h, WIDE, ep) + trajectory_energy_wh(v.trajectory, ep)
            assert wh <= WIDE.usable_wh + 1e-9 and wh == pytest.approx(s.energy_wh[v.id])
            start = plan.vehicle(v.id).trajectory.position(0.0)
            for t in (0.0, v.trajectory.duration_s):
                stt = v.trajectory.state_at(t)
                assert np.linalg.norm(stt.pos_enu - start) < 1e-6
                assert np.linalg.norm(stt.vel_enu) < 1e-6 and np.linalg.norm(stt.acc_enu) < 1e-6
            for c in v.captures:  # on the trajectory at its time
                assert np.linalg.norm(v.trajectory.position(c.t_s) - c.pos_enu) < 1e-6
            got += [tuple(np.round(c.pos_enu, 6)) for c in v.captures]
        sp = out.sortie_plans()[s.index - 1]
        assert check_plan(sp, params, None, 0.0) == []
        for i in range(len(s.vehicles)):
            for j in range(i + 1, len(s.vehicles)):
                d, _ = min_separation(s.vehicles[i].trajectory, s.vehicles[j].trajectory)
                assert d >= params.safety.d_safe_m
    reached = [tuple(np.round(c.pos_enu, 6)) for i in res.assigned
               for c in res.tasks[i].captures]
    own = sum(len(v.captures) for s in plan.sorties[k:] for v in s.vehicles if v.id != dropped)
    # each re-allocated capture flown exactly once, beside the others' own ones
    assert len(got) == own + len(reached) and not Counter(reached) - Counter(got)
    assert res.captures_reallocated == len(reached)


@settings(max_examples=3, deadline=None, phases=[Phase.explicit, Phase.generate],
          suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(dropped=st.sampled_from(["uav1", "uav2", "uav3"]), k=st.sampled_from([1, 2]),
       frac=st.floats(0.0, 1.0))
def test_resplit_invariants(split3, dropped: str, k: int, frac: float) -> None:
    plan, params = split3
    a, b = plan.sorties[k - 1].plan_span_s
    from_s = a + frac * (b - a)
    res = replan_sorties(plan, dropped, k, from_s, open_sky_context(params))
    _check_invariants(plan, res, dropped, k, from_s, params)
    if k == len(plan.sorties):  # dropped in the last sortie: only appended sorties fly it
        assert res.added_sorties == len(res.plan.sorties) - k


def test_resplit_figures_file_and_errors(split3, tmp_path: Path) -> None:
    plan, params = split3
    from_s = plan.sorties[0].plan_span_s[1] * 0.5
    res = replan_sorties(plan, "uav2", 1, from_s, open_sky_context(params))
    _check_invariants(plan, res, "uav2", 1, from_s, params)
    s = res.summary()
    assert s["captures_reallocated"] > 0 and s["captures_unreachable"] == 0
    assert s["coverage_reachable"] == 1.0 and s["added_sorties"] == res.added_sorties >= 1
    assert s["added_time_s"] > 0 and s["sorties"] == len(res.plan.sorties)
    assert res.plan.metrics["sortie_replans"][-1] == s
    write_plan(res.plan, tmp_path / "p.json")
    back = read_plan(tmp_path / "p.json")
    assert [x.replan for x in back.sorties] == [x.replan for x in res.plan.sorties]
    assert back.sorties[0].replan is None and back.sorties[1].replan["dropped"] == "uav2"
    with pytest.raises(PlanningError, match="not a vehicle"):
        replan_sorties(plan, "uav9", 1, from_s, open_sky_context(params))
    with pytest.raises(PlanningError, match="sortie 3"):
        replan_sorties(plan, "uav2", 3, from_s, open_sky_context(params))
