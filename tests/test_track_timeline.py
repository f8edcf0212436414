"""``Track.timeline`` hands out the same Timeline while nothing it is made of changed: after
any sequence of ``add``, ``truncate`` and direct end-state assignments (as
planner.mission.legs._routes makes) it holds ``reference_timeline``'s arrays (computed afresh)
byte for byte, with and without the braking leg's limits."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.mission import Track
from planner.params import PlannerParams, VehicleLimits
from planner.search import Timeline

P = PlannerParams()


def _same(a: Timeline, b: Timeline) -> bool:
    return all(x.tobytes() == y.tobytes() and x.shape == y.shape
               for x, y in ((a.t0_s, b.t0_s), (a.T_s, b.T_s), (a.coeffs, b.coeffs)))


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 2**32 - 1), st.lists(st.integers(-4, 4), min_size=1, max_size=25))
def test_the_remembered_timeline_is_the_fresh_one(seed: int, steps: list[int]) -> None:
    """steps: k >= 1 adds k segments, 0 sets the end state directly (moving or at rest),
    k < 0 truncates |k| segments; the timeline is asked after every step with the limits,
    without them, and with the limits again."""
    rng = np.random.default_rng(seed)
    tr = Track(vid="uav1", launch=np.zeros(3), start=np.array([0.0, 0.0, 10.0]))
    for k in steps:
        if k > 0:
            for _ in range(k):
                tr.add(rng.normal(size=(3, 6)), float(rng.uniform(0.5, 5.0)),
                       rng.normal(size=3), rng.normal(size=3) * float(rng.integers(0, 2)))
        elif k == 0:
            tr.pos, tr.vel = rng.normal(size=3), rng.normal(size=3) * float(rng.integers(0, 2))
        else:
            n = max(0, len(tr.T) + k)
            tr.truncate(n, rng.normal(size=3), np.zeros(3), float(sum(tr.T[:n])))
        for lim in (P.limits, None, P.limits):
            assert _same(tr.timeline(lim), tr.reference_timeline(lim))


def test_the_same_timeline_is_handed_out_until_a_change() -> None:
    tr = Track(vid="uav1", launch=np.zeros(3), start=np.zeros(3))
    tr.add(np.arange(18.0).reshape(3, 6), 2.0, np.ones(3), np.ones(3))
    a = tr.timeline(P.limits)
    assert tr.timeline(P.limits) is a
    slow = VehicleLimits(v_xy_mps=P.limits.v_xy_mps / 2)
    assert tr.timeline(slow) is not a  # other limits: another braking leg
    assert _same(tr.timeline(slow), tr.reference_timeline(slow))
    b = tr.timeline(P.limits)
    tr.vel = np.zeros(3)  # set directly (no version change): no braking leg now
    c = tr.timeline(P.limits)
    assert c is not b and len(c.T_s) == 1 and len(b.T_s) == 2
