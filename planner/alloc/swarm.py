"""The particle swarm that ``planner.alloc.allocation.allocate`` runs: pyswarms' GlobalBestPSO
(star topology, periodic boundary handling, unmodified velocities, no velocity clamp, constant
options), written out.

``global_best_pso`` is what ``GlobalBestPSO(...).optimize(cost, iters)`` computes, step for
step: the same draws from numpy's global RNG in the same order (the constructor's two velocity
draws, of which the second is the swarm's: pyswarms resets the swarm twice; two uniform draws
per velocity update), the same arithmetic in the same order (so the same bits), the same
``ftol`` / ``ftol_iter`` stop and the same result (the best cost and the personal best of the
particle with the lowest personal-best cost). ``reference_global_best_pso`` runs pyswarms
itself; the tests compare the two bit for bit, RNG state after the run included.

Why: a planning run allocates once per round (27 times on town). pyswarms builds five
``Reporter`` objects per optimiser (each reads its logging configuration, ~30 ms in all) and
runs its handlers and history bookkeeping every iteration, about as much CPU as the fitness
itself (``SwarmFitness``); here an iteration is the fitness plus a dozen numpy calls.

pyswarms' logging defect (for the reference only, since the planner no longer constructs a
pyswarms optimiser): constructing one runs ``logging.config.dictConfig`` on the root logger
(replacing the application's handlers and writing ``report.log`` into the working directory)
unless the environment variable LOG_CFG names a YAML file. ``contain_pyswarms_logging`` writes a
YAML file with ``version: 1`` and ``incremental: true`` (a no-op configuration) to a private
temporary directory and points LOG_CFG at it; pyswarms' own INFO chatter is set to WARNING.
"""

from __future__ import annotations

import atexit
import logging
import os
import shutil
import tempfile
from collections import deque
from collections.abc import Callable

import numpy as np

from planner.arrays import FloatArray

CostFn = Callable[[FloatArray], FloatArray]

_LOG_CFG_TEXT = "version: 1\nincremental: true\n"
_log_cfg_path: str | None = None


def contain_pyswarms_logging() -> None:
    """Point LOG_CFG at a no-op logging config (created once in a private temp dir)."""
    global _log_cfg_path
    if _log_cfg_path is None or not os.path.exists(_log_cfg_path):
        d = tempfile.mkdtemp(prefix="reconfleet-pyswarms-")
        atexit.register(shutil.rmtree, d, True)
        path = os.path.join(d, "logging.yaml")
        with open(path, "w", encoding="utf-8") as f:
            f.write(_LOG_CFG_TEXT)
        _log_cfg_path = path
    os.environ["LOG_CFG"] = _log_cfg_path
    logging.getLogger("pyswarms").setLevel(logging.WARNING)


def global_best_pso(cost: CostFn, init_pos: FloatArray, lo: float, hi: float, c1: float,
                    c2: float, w: float, iters: int, ftol: float = -np.inf, ftol_iter: int = 1
                    ) -> tuple[float, FloatArray]:
    """Minimise cost (P, n) -> (P,) over the box [lo, hi]^n from the particles init_pos (P, n)
    (inside the box): pyswarms' GlobalBestPSO(n_particles=P, dimensions=n, options={c1, c2,
    w}, bounds=(lo, hi), init_pos, ftol, ftol_iter).optimize(cost, iters), written out (module
    docstring). -> (best cost, best position (n,))."""
    pos = np.array(init_pos, dtype=np.float64)
    if pos.ndim != 2 or not (np.all(lo <= pos) and np.all(pos <= hi)):
        raise ValueError("global_best_pso: init_pos must be (P, n) inside [lo, hi]")
    if not (isinstance(ftol_iter, int) and ftol_iter > 0):
        raise ValueError("global_best_pso: ftol_iter must be a positive int")
    shape = pos.shape
    np.random.random_sample(size=shape)  # the first reset's velocity (pyswarms draws it too)
    vel = (1 - 0) * np.random.random_sample(size=shape) + 0  # the swarm's velocity
    lb, ub = np.full(shape, lo), np.full(shape, hi)
    span = np.abs(ub - lb)
    pbest_pos = pos
    pbest_cost = np.full(shape[0], np.inf)
    best_pos: FloatArray = np.array([])
    best_cost: float = np.inf
    history: deque[bool] = deque(maxlen=ftol_iter)
    for i in range(iters):
        current = cost(pos)
        better = current < pbest_cost
        pbest_pos = np.where(~better[:, None], pbest_pos, pos)
        pbest_cost = np.where(~better, pbest_cost, current)
        before = best_cost
        if np.min(pbest_cost) < best_cost:
            best_pos = pbest_pos[np.argmin(pbest_cost)]
            best_cost = np.min(pbest_cost)
        history.append(bool(np.abs(best_cost - before) < ftol * (1 + np.abs(before))))
        if i >= ftol_iter and all(history):
            break
        cognitive = c1 * np.random.uniform(0, 1, shape) * (pbest_pos - pos)
        social = c2 * np.random.uniform(0, 1, shape) * (best_pos - pos)
        vel = (w * vel) + cognitive + social
        moved = pos + vel  # pyswarms: a copy of the position, += velocity
        low, high = moved < lb, moved > ub
        moved = np.where(low, ub - np.mod(lb - moved, span), moved)
        pos = np.where(high, lb + np.mod(moved - ub, span), moved)
    return best_cost, pbest_pos[pbest_cost.argmin()].copy()


def reference_global_best_pso(cost: CostFn, init_pos: FloatArray, lo: float, hi: float,
                              c1: float, c2: float, w: float, iters: int,
                              ftol: float = -np.inf, ftol_iter: int = 1
                              ) -> tuple[float, FloatArray]:
    """``global_best_pso`` by pyswarms itself (the tests compare the two)."""
    contain_pyswarms_logging()
    import pyswarms  # imported only after LOG_CFG is set

    n = np.shape(init_pos)[1]
    opt = pyswarms.single.GlobalBestPSO(
        n_particles=np.shape(init_pos)[0], dimensions=n, options={"c1": c1, "c2": c2, "w": w},
        bounds=(np.full(n, lo), np.full(n, hi)), init_pos=init_pos, ftol=ftol,
        ftol_iter=ftol_iter)
    best_cost, best_pos = opt.optimize(lambda X, **_: cost(X), iters=iters, verbose=False)
    return float(best_cost), np.asarray(best_pos)
