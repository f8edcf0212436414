"""The search's small memos (issue 13 part 2, planning time) against the computation they
remember: ``ContributionCache.best_direction`` with its per-previous-yaw memo of the yaw changes
is the formula computed afresh (``reference_best_direction`` below), bit for bit, for repeated
yaws, yaws of the direction set, -0.0, NaN, and more distinct yaws than the memo keeps."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.search.contributions as contributions_module
from planner.params import PlannerParams
from planner.search import ContributionCache

PARAMS = PlannerParams()


class _Fixed:
    """A contribution source whose contributions per candidate are given."""

    def __init__(self, c: np.ndarray) -> None:
        self.c = c

    def query(self, pos: np.ndarray, cap_h: float | None = None) -> tuple[np.ndarray, int]:
        row = self.c[int(pos[0])]
        return row, int(np.argmax(row))


def reference_best_direction(c: np.ndarray, dir_yaw: np.ndarray, prev_yaw: float | None,
                             T_s: float) -> tuple[int, float]:
    """``best_direction`` as written before the memo: the yaw changes computed each call."""
    if prev_yaw is None:
        i = int(np.argmax(c))
        return i, float(c[i])
    dyaw = np.abs((dir_yaw - prev_yaw + math.pi) % (2 * math.pi) - math.pi)
    reach = math.radians(PARAMS.limits.yaw_rate_dps) * T_s * PARAMS.search.yaw_rate_fraction
    ok = dyaw <= max(reach, float(dyaw.min()) + 1e-9)
    i = int(np.argmax(np.where(ok, c, -np.inf)))
    return i, float(c[i])


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), k=st.integers(1, 40), calls=st.integers(1, 60),
       memo=st.integers(1, 8))
def test_best_direction_with_its_memo_is_the_formula(seed: int, k: int, calls: int,
                                                     memo: int) -> None:
    rng = np.random.default_rng(seed)
    dir_yaw = rng.uniform(-math.pi, math.pi, k)
    n_cand = 5
    c = rng.normal(size=(n_cand, k))
    cands = np.column_stack([np.arange(n_cand, dtype=np.float64), np.zeros((n_cand, 2))])
    cache = ContributionCache(cands, _Fixed(c), dir_yaw, PARAMS)  # type: ignore[arg-type]
    pool = [None, 0.0, -0.0, math.nan, math.pi, -math.pi, *dir_yaw[:3].tolist(),
            *rng.uniform(-10, 10, 4).tolist()]
    old = contributions_module.YAW_MEMO_SIZE
    contributions_module.YAW_MEMO_SIZE = memo  # fewer than the distinct yaws: cleared often
    try:
        for _ in range(calls):
            cand = int(rng.integers(n_cand))
            prev = pool[int(rng.integers(len(pool)))]
            T_s = float(rng.choice([0.0, 0.5, 3.0, 30.0]))
            got = cache.best_direction(cand, prev, T_s)
            want = reference_best_direction(c[cand], dir_yaw, prev, T_s)
            assert got[0] == want[0]
            assert np.float64(got[1]).tobytes() == np.float64(want[1]).tobytes()
        assert len(cache._yaw_memo) <= memo
    finally:
        contributions_module.YAW_MEMO_SIZE = old
