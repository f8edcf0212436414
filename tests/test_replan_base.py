"""The re-plan's start state from the plan's chains (planner.mission.replan_base) against its
reference (the same views committed one by one on the pristine state, in the same canonical
order): the same h, the same stored observations, for drops early and late, a capture that
failed (a view missing in the middle of the chain) and a view the plan does not hold; a
re-plan with the base gives the re-plan without it; a re-plan stays within its work budget, and
its refinement (fleet.mission.refine's second re-plan) flies it until its own splice and covers
at least as much."""

from __future__ import annotations

import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from replan_helpers import REPLAN, box_plan, box_prep, drop_inputs

from planner.io import Capture
from planner.mission import ReplanBase, chain_index, reference_start_state
from planner.mission.replan import replan


@lru_cache(maxsize=1)
def _base() -> ReplanBase:
    return ReplanBase.build(box_plan(), box_prep())


def _same_state(a: Any, b: Any) -> None:
    assert a.n_views == b.n_views
    np.testing.assert_allclose(a.h, b.h, rtol=1e-12, atol=1e-12)
    for name in ("_m", "_seen", "_obs_view"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    used = np.arange(a.max_obs)[None, :] < np.minimum(a._m, a.max_obs)[:, None]  # stored slots
    for name in ("_obs_u", "_obs_d", "_obs_cos", "_acc"):  # (a rollback leaves the others)
        np.testing.assert_allclose(getattr(a, name)[used], getattr(b, name)[used], rtol=1e-6,
                                   atol=1e-9)
    assert a.coverage_fraction() == b.coverage_fraction()


@pytest.mark.parametrize("t_drop", [2.0, 6.0, 11.0])
def test_start_state_from_the_chain_equals_the_reference(t_drop: float) -> None:
    plan, base = box_plan(), _base()
    done, _, _ = drop_inputs(plan, "uav2", t_drop, t_drop + 4.0)
    views = [(vid, c) for vid, cs in done.items() for c in cs]
    views += [(v.id, c) for v in plan.vehicles if v.id != "uav2" for c in v.captures
              if c.t_s > t_drop + 4.0]
    order = chain_index(plan, ["uav2"])
    fast = base.start_state(["uav2"], views)
    _same_state(fast, reference_start_state(base.pristine, order, views))
    assert fast.n_views == len(views) < sum(len(v.captures) for v in plan.vehicles)
    # a capture of uav1 that failed (missing in the middle), one view the plan does not hold
    v1 = [c for vid, c in views if vid == "uav1"]
    extra = Capture(99.0, np.asarray(v1[0].pos_enu) + np.array([0.5, 0.0, 0.0]),
                    v1[0].yaw_rad, v1[0].gimbal_pitch_rad)
    views2 = [(vid, c) for vid, c in views if c is not v1[len(v1) // 2]] + [("uav3", extra)]
    _same_state(base.start_state(["uav2"], views2),
                reference_start_state(base.pristine, order, views2))
    assert base.pristine.n_views == 0  # the chains and the pristine state left as they were
    assert base.chains["uav2"].recon.n_views == sum(len(v.captures) for v in plan.vehicles)


def test_a_replan_with_the_base_is_the_replan_without_it() -> None:
    plan, prep = box_plan(), box_prep()
    done, states, kos = drop_inputs(plan, "uav2", 6.0, 10.0)
    a = replan(plan, prep, done, states, 10.0, ["uav2"], kos, REPLAN, base=_base())
    b = replan(plan, prep, done, states, 10.0, ["uav2"], kos, REPLAN)
    assert a.coverage_full == _base().coverage_full
    assert a.coverage_reachable == b.coverage_reachable
    assert a.coverage_done == b.coverage_done
    for vid in a.trajectories:
        ta, tb = a.trajectories[vid], b.trajectories[vid]
        np.testing.assert_array_equal(ta.t0_s, tb.t0_s)
        np.testing.assert_array_equal(ta.coeffs, tb.coeffs)
        assert [c.t_s for c in a.captures[vid]] == [c.t_s for c in b.captures[vid]]


def test_a_refinement_flies_the_first_replan_until_its_splice_and_covers_at_least_as_much(
) -> None:
    """fleet.mission.refine's second re-plan, from the first one's trajectories and captures."""
    import dataclasses

    plan, prep = box_plan(), box_prep()
    done, states, kos = drop_inputs(plan, "uav2", 6.0, 10.0)
    first = replan(plan, prep, done, states, 10.0, ["uav2"], kos,
                   REPLAN.model_copy(update={"max_expansions_total": 4}), base=_base())
    assert first.stop_reason.startswith("re-plan work budget")
    assert first.expansions <= 4  # no search beyond the work budget
    t2 = 14.0
    flown = dataclasses.replace(plan, vehicles=[
        dataclasses.replace(v, trajectory=first.trajectories[v.id], captures=[
            c for c in v.captures if c.t_s <= 10.0] + first.captures[v.id])
        if v.id in first.trajectories else v for v in plan.vehicles])
    done2 = {v.id: [c for c in v.captures if c.t_s <= (6.0 if v.id == "uav2" else t2)]
             for v in flown.vehicles}
    st2 = {vid: (t.position(t2), t.derivative(t2, 1), t.derivative(t2, 2))
           for vid, t in first.trajectories.items()}
    second = replan(flown, prep, done2, st2, t2, ["uav2"], kos, REPLAN, base=_base())
    for vid, t in second.trajectories.items():
        ts = np.linspace(0.0, t2, 200)
        np.testing.assert_allclose(t.position(ts), first.trajectories[vid].position(ts),
                                   atol=1e-9)
        for o in range(3):
            np.testing.assert_allclose(t.derivative(t2 + 1e-9, o), st2[vid][o], atol=1e-5)
    assert second.expansions > first.expansions
    assert second.coverage_reachable >= first.coverage_reachable
