"""The fleet's planned pair separation (what the safety watch reads every round): the vectorised
``_pair_min_distance`` against its loop twin, on plan trajectories and return legs alike, and
``positions`` against ``position`` for both trajectory kinds."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.mission.planned import _pair_min_distance, _pair_min_distance_reference
from fleet.stream import LegPath, Trajectory
from planner.traj import PiecewiseQuintic

#: a batch of positions against one-by-one evaluation: a few ulp of metres
POSITION_RTOL = 1e-13
POSITION_ATOL_M = 1e-12

_coord = st.floats(-200.0, 200.0, allow_nan=False)
_point = st.tuples(_coord, _coord, st.floats(0.0, 60.0, allow_nan=False))
_duration = st.floats(0.5, 40.0, allow_nan=False)


@st.composite
def leg_paths(draw: st.DrawFn) -> LegPath:
    k = draw(st.integers(1, 4))
    pts = draw(st.lists(_point, min_size=k + 1, max_size=k + 1))
    return LegPath(pts, draw(st.lists(_duration, min_size=k, max_size=k)),
                   draw(st.floats(-3.0, 3.0)))


@st.composite
def quintics(draw: st.DrawFn) -> PiecewiseQuintic:
    m = draw(st.integers(1, 4))
    T = draw(st.lists(_duration, min_size=m, max_size=m))
    t0 = np.concatenate([[0.0], np.cumsum(T)[:-1]])
    seed = draw(st.integers(0, 2**32 - 1))
    coeffs = np.random.default_rng(seed).normal(0.0, 5.0, (m, 4, 6))
    return PiecewiseQuintic(t0, T, coeffs)


_path = st.one_of(leg_paths(), quintics())


@st.composite
def path_sets(draw: st.DrawFn) -> dict[str, tuple[Trajectory, float]]:
    ids = draw(st.lists(st.sampled_from(["v1", "v2", "v3", "v4", "v5"]), min_size=0,
                        max_size=5, unique=True))
    out: dict[str, tuple[Trajectory, float]] = {}
    for vid in ids:
        traj = draw(_path)
        # path times before the start and past the end as well (both clamp to the ends)
        out[vid] = (traj, draw(st.floats(-10.0, traj.duration_s + 10.0, allow_nan=False)))
    return out


@settings(max_examples=80, deadline=None)
@given(paths=path_sets(), horizon_s=st.floats(0.0, 60.0, allow_nan=False),
       n=st.integers(1, 12))
def test_the_vectorised_pair_separation_equals_its_loop_twin(
        paths: dict[str, tuple[Trajectory, float]], horizon_s: float, n: int) -> None:
    fast = _pair_min_distance(paths, horizon_s, n)
    ref = _pair_min_distance_reference(paths, horizon_s, n)
    assert fast.keys() == ref.keys()
    expected_pairs = len(paths) * (len(paths) - 1) // 2 if len(paths) >= 2 else 0
    assert len(fast) == expected_pairs
    assert all(a < b for a, b in fast)
    assert fast == ref  # the same arithmetic in the same order: equal to the last bit


@settings(max_examples=60, deadline=None)
@given(traj=_path, ts=st.lists(st.floats(-20.0, 200.0, allow_nan=False), min_size=1,
                               max_size=12))
def test_positions_is_position_at_each_time(traj: Trajectory, ts: list[float]) -> None:
    batch = traj.positions(np.asarray(ts))
    assert batch.shape == (len(ts), 3)
    one_by_one = np.array([traj.position(t) for t in ts])
    # equal up to rounding: numpy's SIMD code (AVX-512 here) may round a batch 1 ulp apart
    np.testing.assert_allclose(batch, one_by_one, rtol=POSITION_RTOL, atol=POSITION_ATOL_M)


def test_two_paths_flying_apart_are_closest_now() -> None:
    # a hand-checked case: two legs from 10 m apart, flying apart along x
    a = LegPath([[0.0, 0.0, 10.0], [-50.0, 0.0, 10.0]], [10.0], 0.0)
    b = LegPath([[10.0, 0.0, 10.0], [60.0, 0.0, 10.0]], [10.0], 0.0)
    paths: dict[str, tuple[Trajectory, float]] = {"b": (b, 0.0), "a": (a, 0.0)}
    got = _pair_min_distance(paths, 5.0, 9)
    assert list(got) == [("a", "b")]
    assert got[("a", "b")] == 10.0
