"""``Track.energy`` remembers its value between changes of the segments: after any sequence of
``add`` and ``truncate`` it is ``reference_energy`` (computed afresh) bit for bit, and a change
of the limits is seen."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.mission import Track
from planner.params import PlannerParams, VehicleLimits

P = PlannerParams()


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(-3, 4), min_size=1, max_size=25))
def test_the_remembered_energy_is_the_fresh_one(seed: int, steps: list[int]) -> None:
    """steps: k >= 0 adds k + 1 segments, k < 0 truncates |k| segments; energy is asked after
    every step, as the outer loop asks."""
    rng = np.random.default_rng(seed)
    tr = Track(vid="uav1", launch=np.zeros(3), start=np.array([0.0, 0.0, 10.0]))
    for k in steps:
        if k >= 0:
            for _ in range(k + 1):
                tr.add(rng.normal(size=(3, 6)), float(rng.uniform(0.5, 5.0)),
                       rng.normal(size=3), rng.normal(size=3))
        else:
            n = max(0, len(tr.T) + k)
            tr.truncate(n, rng.normal(size=3), np.zeros(3), float(sum(tr.T[:n])))
        assert tr.energy(P) == tr.reference_energy(P)
        assert tr.energy(P) == tr.reference_energy(P)  # the remembered value


def test_other_limits_are_not_answered_from_memory() -> None:
    tr = Track(vid="uav1", launch=np.zeros(3), start=np.zeros(3))
    tr.add(np.arange(18.0).reshape(3, 6), 2.0, np.ones(3), np.zeros(3))
    e = tr.energy(P)
    slow = P.model_copy(update={"limits": VehicleLimits(v_xy_mps=P.limits.v_xy_mps / 2)})
    assert tr.energy(slow) == tr.reference_energy(slow) != e
    assert tr.energy(P) == e
