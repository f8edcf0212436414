"""The planner's re-plan when a vehicle drops out (issue 14, part 2): planner.mission.replan.

- the new trajectories start exactly at the predicted states at the splice time and are C2
  everywhere after it (every knot checked from both sides);
- they keep d_safe + margin from each other (exact, planner.mission.separation) and from the dropped
  vehicle's keep-out column, and d_clear from the mesh;
- a column on a remaining vehicle's own path cuts its kept path before it gets there;
- the coverage bookkeeping counts the captures already taken: with every capture taken there is
  nothing to re-plan; a vehicle already inside the keep-out gets no re-plan (ReplanError).
"""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from replan_helpers import REPLAN, box_plan, box_prep, drop_inputs

from planner.mission import ReplanError, drop_keepout, min_separation, splice
from planner.mission.replan import replan
from planner.search import Keepout
from planner.traj import PiecewiseQuintic, deriv_coeffs, min_jerk_through, polyval

T_DROP, T_SPLICE = 6.0, 10.0
#: the re-plan of these tests: 40 expansions per search instead of the fixtures' 12, enough for
#: uav2's work to come back (on the AVX-512 machine since 2026-12-25 its plan runs to 52 s with
#: 12 photos, most after the drop: 12 expansions brought 0.29 of the full plan's 0.48 back, 40
#: bring 0.465)
_REPLAN = REPLAN.model_copy(update={"search_max_expansions": 40})


@lru_cache(maxsize=1)
def _result() -> Any:
    plan = box_plan()
    done, states, kos = drop_inputs(plan, "uav2", T_DROP, T_SPLICE)
    return replan(plan, box_prep(), done, states, T_SPLICE, ["uav2"], kos, _REPLAN), states, kos


def _side_limits(traj: PiecewiseQuintic, k: int) -> tuple[np.ndarray, np.ndarray]:
    """(3, 3) pos/vel/acc at the end of segment k-1 and at the start of segment k."""
    c_prev, c_next = traj.coeffs[k - 1, :3], traj.coeffs[k, :3]
    left = np.array([polyval(deriv_coeffs(c_prev, o), np.float64(traj.T_s[k - 1]))
                     for o in range(3)])
    right = np.array([c_next[:, 0], c_next[:, 1], 2 * c_next[:, 2]])
    return left, right


def test_new_trajectories_start_at_the_predicted_state_and_stay_c2() -> None:
    res, states, _ = _result()
    assert sorted(res.trajectories) == ["uav1", "uav3"]
    old = {v.id: v.trajectory for v in box_plan().vehicles}
    for vid, traj in res.trajectories.items():
        want = np.array(states[vid])
        for t in (T_SPLICE - 1e-7, T_SPLICE, T_SPLICE + 1e-7):
            got = np.array([traj.position(t), traj.derivative(t, 1), traj.derivative(t, 2)])
            assert np.max(np.abs(got - want)) < 1e-5, (vid, t, got - want)
        ts = np.linspace(0.0, T_SPLICE - 1e-6, 50)  # the old plan before the splice
        assert np.allclose(traj.position(ts), old[vid].position(ts))
        for k in range(1, traj.n_segments):  # C2 at every knot
            left, right = _side_limits(traj, k)
            assert np.max(np.abs(left - right)) < 1e-6, (vid, k, float(traj.t0_s[k]))
        assert not traj.check_limits(box_prep().params.limits, rtol=1e-3)
        end = traj.end_state()  # at rest at its start point
        assert np.linalg.norm(end.vel_enu) < 1e-6
        assert np.linalg.norm(end.pos_enu - old[vid].position(0.0)) < 1e-6


def test_new_trajectories_keep_d_safe_plus_margin_from_each_other_and_the_keepout() -> None:
    res, _, kos = _result()
    sf = box_prep().params.safety
    need = sf.d_safe_m + sf.separation_margin_m
    a, b = res.trajectories["uav1"], res.trajectories["uav3"]
    assert min_separation(a, b, t_start_s=T_SPLICE).d_min_m >= need
    for traj in (a, b):
        t = np.arange(T_SPLICE, traj.duration_s, 0.02)
        assert float(np.min(kos[0].distance(traj.position(t)))) >= need
    assert res.min_keepout_m >= need and res.min_separation_m >= need
    assert res.min_clearance_m >= sf.d_clear_m - 0.1
    # the work of uav2 was re-allocated: new captures, coverage back to the full plan's
    assert sum(res.new_captures.values()) > 0
    assert res.coverage_reachable >= 0.9 * res.coverage_full > res.coverage_done
    assert res.summary()["added_time_s"] == pytest.approx(res.added_time_s, abs=0.06)


def test_a_column_on_a_vehicles_own_path_cuts_it_before_it_gets_there() -> None:
    plan = box_plan()
    v1 = next(v for v in plan.vehicles if v.id == "uav1")
    t_splice = 4.0
    done, states, _ = drop_inputs(plan, "uav2", 2.0, t_splice)
    # a column where uav1's own path passes at t = 12 s (after the splice, before its own end)
    p = v1.trajectory.position(12.0)
    ko = Keepout(np.asarray(p[:2]), -1.0, float(p[2]) + 2.0)
    res = replan(plan, box_prep(), done, states, t_splice, ["uav2"], [ko], REPLAN)
    sep = box_prep().params.safety.planned_separation_m
    first_near = min(t for t in np.arange(t_splice, 12.0, 0.05)
                     if ko.distance(v1.trajectory.position(t)) < sep)
    assert t_splice < res.kept_until_s["uav1"] <= first_near - REPLAN.keep_brake_margin_s
    t = np.arange(t_splice, res.trajectories["uav1"].duration_s, 0.02)
    assert float(np.min(ko.distance(res.trajectories["uav1"].position(t)))) >= sep - 0.1


def test_every_capture_taken_means_nothing_to_replan_and_a_vehicle_inside_the_column_fails(
) -> None:
    plan = box_plan()
    _, states, kos = drop_inputs(plan, "uav2", T_DROP, T_SPLICE)
    everything = {v.id: list(v.captures) for v in plan.vehicles}
    res = replan(plan, box_prep(), everything, states, T_SPLICE, ["uav2"], kos, REPLAN)
    assert res.coverage_done == pytest.approx(res.coverage_full)
    assert res.stop_reason == "coverage of the full plan reached"
    assert box_prep().recon.n_views == 0  # the prepared scene's ReconState left as it was
    p1 = states["uav1"][0]
    with pytest.raises(ReplanError, match="uav1"):
        replan(plan, box_prep(), everything, states, T_SPLICE, ["uav2"],
               [drop_keepout(p1 + np.array([1.0, 0.0, 0.0]), 0.0, REPLAN)], REPLAN)


def test_splice_cuts_the_old_segment_and_holds_after_its_end() -> None:
    old = min_jerk_through(np.array([[0, 0, 5], [10, 0, 5], [10, 10, 5.0]]))
    t_s = float(old.t0_s[1]) * 0.5 + float(old.t0_s[0]) * 0.5
    st = old.state_at(t_s)
    new = min_jerk_through(np.array([st.pos_enu, [0, 10, 5.0]]), None, st.vel_enu, np.zeros(3),
                           st.acc_enu, np.zeros(3), t_start_s=t_s)
    s = splice(old, new, t_s)
    for o in range(3):
        assert np.allclose(s.derivative(t_s - 1e-9, o), old.derivative(t_s, o), atol=1e-6)
        assert np.allclose(s.derivative(t_s + 1e-9, o), new.derivative(t_s, o), atol=1e-6)
    late = old.duration_s + 3.0
    rest = PiecewiseQuintic([late], [1.0], np.zeros((1, 4, 6)) + 0.0)
    held = splice(old, rest, late)
    assert np.allclose(held.position(old.duration_s + 1.0), old.position(old.duration_s))
    with pytest.raises(ValueError, match="starts at"):
        splice(old, new, t_s + 1.0)
