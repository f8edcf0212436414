"""Global-best particle swarm, pyswarms' ``GlobalBestPSO`` without its bookkeeping:
``global_best_pso`` (issue 13 part 2, planning time).

``planner.alloc.allocation.allocate`` ran pyswarms 1.3's GlobalBestPSO (star topology, the
"periodic" boundary handler, the "unmodified" velocity handler, no velocity clamp, no options
strategy) for every round's allocation: 32 optimisations of 150 iterations on town, where
pyswarms' own per-iteration work (its topology, handler and history objects: np.tile of the
bounds three times, a mean of the personal-best costs for a history kept in lists, namedtuples)
took about as long as the fitness itself. ``global_best_pso`` does the same arithmetic on the
same arrays in the same order and draws the same numbers from numpy's global RNG in the same
order, so it returns the same bits (tested against pyswarms itself,
planner.alloc.allocation.reference_global_best_pso, in tests/test_alloc_pso.py):

- set-up: pyswarms' ``GlobalBestPSO.__init__`` builds its swarm twice (its base class's
  constructor and its own both call ``reset``), each time drawing a velocity matrix
  ``random_sample((P, D))``; the second one is the swarm's. The initial positions are
  ``init_pos`` (checked within the bounds, as pyswarms does);
- an iteration: the costs of the positions; the personal bests where the cost is lower; the
  global best where the least personal best is lower than it (star topology); the stop test
  on ``ftol`` over the last ``ftol_iter`` iterations (pyswarms' relative test, checked from
  iteration ``ftol_iter`` on); then ``v = w v + c1 U1 (pbest - x) + c2 U2 (gbest - x)`` with U1
  then U2 drawn ``uniform(0, 1, (P, D))``, and ``x + v`` wrapped into the bounds (pyswarms'
  "periodic": below lb -> ub - mod(lb - x, ub - lb), above ub -> lb + mod(x - ub, ub - lb));
- the result: the least personal best cost and the personal best position it belongs to
  (the first such particle, ``argmin``).

Array contracts: init_pos (P, D) float64 within [lb, ub] per column; lb, ub (D,) float64;
cost maps (P, D) -> (P,) float64.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable

import numpy as np

from planner.arrays import FloatArray

Cost = Callable[[FloatArray], FloatArray]
#: (cost, init_pos, lb, ub, c1, c2, w, iters, [ftol, ftol_iter]) -> (best cost, best position)
PsoRun = Callable[..., tuple[float, FloatArray]]


def global_best_pso(cost: Cost, init_pos: FloatArray, lb: FloatArray, ub: FloatArray,
                    c1: float, c2: float, w: float, iters: int, ftol: float = -np.inf,
                    ftol_iter: int = 1) -> tuple[float, FloatArray]:
    """(best cost, best position (D,)) of pyswarms' GlobalBestPSO with these arguments (see the
    module docstring), drawing from numpy's global RNG as it does."""
    pos = np.asarray(init_pos, dtype=np.float64)
    lb = np.asarray(lb, dtype=np.float64)
    ub = np.asarray(ub, dtype=np.float64)
    if pos.ndim != 2 or lb.shape != (pos.shape[1],) or ub.shape != lb.shape:
        raise ValueError(f"global_best_pso: init_pos must be (P, D) and the bounds (D,), got "
                         f"{pos.shape}, {lb.shape}, {ub.shape}")
    if not (np.all(lb <= pos) and np.all(pos <= ub)):
        raise ValueError("global_best_pso: init_pos is out of bounds")
    if iters < 1 or ftol_iter < 1:
        raise ValueError(f"global_best_pso: iters and ftol_iter must be >= 1, got {iters}, "
                         f"{ftol_iter}")
    size = pos.shape
    np.random.random_sample(size=size)  # pyswarms' first swarm's velocity, not used
    vel = np.random.random_sample(size=size)  # (1 - 0) * r + 0 in pyswarms: the same bits
    span = np.abs(ub - lb)  # pyswarms' bound_d row
    pbest_pos = pos
    pbest_cost = np.full(size[0], np.inf)
    best_cost = np.inf
    best_pos = np.zeros(0)
    history: deque[bool] = deque(maxlen=ftol_iter)
    for i in range(iters):
        current = np.asarray(cost(pos))
        better = current < pbest_cost
        pbest_pos = np.where(better[:, None], pos, pbest_pos)
        pbest_cost = np.where(better, current, pbest_cost)
        before = best_cost
        k = int(np.argmin(pbest_cost))
        if pbest_cost[k] < best_cost:
            best_pos, best_cost = pbest_pos[k], float(pbest_cost[k])
        history.append(bool(abs(best_cost - before) < ftol * (1.0 + abs(before))))
        if i >= ftol_iter and all(history):
            break
        cognitive = c1 * np.random.uniform(0, 1, size) * (pbest_pos - pos)
        social = c2 * np.random.uniform(0, 1, size) * (best_pos - pos)
        vel = (w * vel) + cognitive + social
        pos = pos + vel
        low = pos < lb
        high = pos > ub  # both from the moved positions (pyswarms finds both first)
        if low.any():
            pos[low] = (ub - np.mod(lb - pos, span))[low]
        if high.any():
            pos[high] = (lb + np.mod(pos - ub, span))[high]
    return best_cost, pbest_pos[int(np.argmin(pbest_cost))].copy()


__all__ = ["Cost", "PsoRun", "global_best_pso"]
