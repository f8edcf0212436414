"""The allocation's particle swarm (planner.alloc.pso.global_best_pso) against pyswarms' own
GlobalBestPSO (``reference_global_best_pso``), bit for bit: random swarms of every small size,
the allocation's fitness and a cost with ties and plateaus, with and without the stall test
(ftol), bounds the particles leave on both sides (the periodic wrap), and numpy's global RNG
left in the same state; and ``allocate`` giving the same sequences with either."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.alloc import SwarmFitness, allocate, global_best_pso, reference_global_best_pso
from planner.params import AllocationParams


def _run(fn, cost, init, lb, ub, opts, seed):  # type: ignore[no-untyped-def]
    np.random.seed(seed)
    best_cost, best_pos = fn(cost, init.copy(), lb, ub, *opts)
    return best_cost, best_pos, np.random.random()  # the RNG's next draw: its state after


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n=st.integers(1, 12), dim=st.integers(1, 9),
       iters=st.integers(1, 40), stall=st.sampled_from([None, 1, 3, 10]),
       kind=st.sampled_from(["fitness", "steps", "sphere"]),
       w=st.sampled_from([0.4, 0.9, 1.3]))
def test_pso_matches_pyswarms(seed: int, n: int, dim: int, iters: int, stall: int | None,
                              kind: str, w: float) -> None:
    rng = np.random.default_rng(seed)
    lo = float(rng.uniform(-3.0, 1.0))
    hi = lo + float(rng.uniform(0.5, 4.0))
    lb, ub = np.full(dim, lo), np.full(dim, hi)
    init = rng.uniform(lo, hi, (n, dim))
    if kind == "fitness":  # the allocation's own (codes in (1, n_uav + 1))
        n_uav = int(rng.integers(1, 4))
        lo, hi = 1.0 + 1e-6, n_uav + 1.0 - 1e-6
        lb, ub = np.full(dim, lo), np.full(dim, hi)
        init = rng.uniform(lo, hi, (n, dim))
        cost = SwarmFitness(rng.uniform(-50, 50, (dim, 3)), rng.uniform(-50, 50, (n_uav, 3)),
                            rng.normal(size=(n_uav, 3)), AllocationParams(), 80.0)
    elif kind == "steps":  # ties and plateaus: the first best particle must win in both
        def cost(x: np.ndarray) -> np.ndarray:
            return np.floor(np.sum(np.abs(x), axis=1))
    else:
        centre = rng.uniform(lo, hi, dim)

        def cost(x: np.ndarray) -> np.ndarray:
            return np.sum((x - centre) ** 2, axis=1)
    opts = (1.2, 0.8, w, iters) + (() if stall is None else (1e-9, stall))
    a = _run(global_best_pso, cost, init, lb, ub, opts, seed)
    b = _run(reference_global_best_pso, cost, init, lb, ub, opts, seed)
    assert a[0] == b[0]
    assert a[1].tobytes() == b[1].tobytes()
    assert a[2] == b[2]


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_t=st.integers(2, 16), n_uav=st.integers(1, 4),
       stall=st.sampled_from([None, 20]))
def test_allocate_same_with_pyswarms(seed: int, n_t: int, n_uav: int, stall: int | None) -> None:
    rng = np.random.default_rng(seed)
    tasks = rng.uniform(-100, 100, (n_t, 3))
    starts = rng.uniform(-100, 100, (n_uav, 3))
    dirs = rng.normal(size=(n_uav, 3)) * rng.integers(0, 2, size=(n_uav, 1))
    p = AllocationParams(stall_iterations=stall)
    ours = allocate(tasks, starts, dirs, p, seed=seed)
    ref = allocate(tasks, starts, dirs, p, seed=seed, pso=reference_global_best_pso)
    assert ours == ref


def test_pso_rejects_bad_input() -> None:
    init = np.zeros((3, 2))
    with np.testing.assert_raises(ValueError):
        global_best_pso(lambda x: x[:, 0], init, np.ones(2), np.full(2, 2.0), 1, 1, 1, 5)
    with np.testing.assert_raises(ValueError):
        global_best_pso(lambda x: x[:, 0], init, np.zeros(3), np.ones(3), 1, 1, 1, 5)
