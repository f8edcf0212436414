"""``check_limits`` reads all five maxima from two batched ``poly_max_unit`` calls: they must be
the single-purpose methods' values to the last bit, so every plan checked is checked the same."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.params import VehicleLimits
from planner.traj import PiecewiseQuintic


@st.composite
def quintics(draw: st.DrawFn) -> PiecewiseQuintic:
    m = draw(st.integers(1, 6))
    T = draw(st.lists(st.floats(0.2, 30.0, allow_nan=False), min_size=m, max_size=m))
    t0 = np.concatenate([[0.0], np.cumsum(T)[:-1]])
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    coeffs = rng.normal(0.0, draw(st.sampled_from([0.01, 1.0, 20.0])), (m, 4, 6))
    # some segments of lower degree (rest, straight lines): the degree batching of the roots
    coeffs[:, :, draw(st.integers(1, 6)):] *= draw(st.sampled_from([0.0, 1.0]))
    return PiecewiseQuintic(t0, T, coeffs)


@settings(max_examples=150, deadline=None)
@given(traj=quintics())
def test_the_batched_maxima_are_the_single_ones(traj: PiecewiseQuintic) -> None:
    climb, descent = traj.max_vertical_speeds()
    single = (traj.max_horizontal_speed_mps(), climb, descent, traj.max_accel_mps2(),
              traj.max_yaw_rate_dps())
    assert traj._limit_maxima() == single


def test_check_limits_names_each_limit_crossed() -> None:
    # one straight segment, 10 m in 1 s along x with a 90 degree yaw turn: fast, steady height
    c = np.zeros((1, 4, 6))
    c[0, 0, 1] = 10.0
    c[0, 3, 1] = np.pi / 2
    traj = PiecewiseQuintic([0.0], [1.0], c)
    lim = VehicleLimits()
    got = traj.check_limits(lim.model_copy(update={"v_xy_mps": 5.0, "yaw_rate_dps": 45.0}))
    assert [p.split(" ")[0] for p in got] == ["horizontal", "yaw"]
    assert traj.check_limits(lim.model_copy(update={"v_xy_mps": 10.5,
                                                    "yaw_rate_dps": 91.0})) == []
