"""Task allocation by particle swarm over a real-coded vector (paper 3.2, eq. 10).

Codec (paper Tables 1-2): a solution is a real vector x of N_t values in (1, N_uav + 1). Task j
goes to vehicle floor(x_j) (1-based; 0-based index floor(x_j) - 1 here) and each vehicle visits
its tasks in ascending order of their codes. Ties are broken by task index. ``encode`` gives the
k-th of a vehicle's n tasks the code u + 1 + k / (n + 1), so decode(encode(s)) == s.

Fitness f = k4 beta_max + k5 d_ave + k6 d_delta (eq. 10), normalised so the weights mean what
they say (every term is dimensionless and of order 1):
- beta_max / pi: the largest inflection angle along any vehicle's sequence, counting the turn from
  the vehicle's start velocity direction onto its first leg (a zero start direction, i.e. at rest,
  makes no turn) and the turn at every task between its incoming and outgoing legs;
- d_ave / d_ref: the mean leg length over all vehicles, legs start -> first task and task ->
  task (one incoming leg per task, so the mean is over N_t legs);
- d_delta / d_ref: the longest minus the shortest sequence length, where a sequence's length is the
  sum of its legs. An empty sequence has length 0 and no angles: an idle vehicle costs exactly
  the imbalance it creates (it pulls the shortest length to 0).
d_ref is the diagonal of the bounding box of the tasks and start points (pass ``d_ref_m`` to fix
it, e.g. the scene diagonal). The return legs home are not part of the fitness (they are
planned afterwards; the paper's fitness ends at the last task).

Optimiser: pyswarms GlobalBestPSO over the box [1 + eps, N_uav + 1 - eps]^N_t with the
AllocationParams (particles, iterations, c1, c2, w), one particle seeded with the greedy
nearest-task sequence encoding. pyswarms draws from numpy's global RNG: ``allocate`` seeds it and
restores the caller's RNG state afterwards, so the same seed gives the same allocation and the
caller's random stream is untouched.

pyswarms' logging defect: constructing an optimiser runs ``logging.config.dictConfig`` on the
root logger (replacing the application's handlers and writing ``report.log`` into the working
directory) unless the environment variable LOG_CFG names a YAML file. We write a YAML file with
``version: 1`` and ``incremental: true`` (a no-op configuration) to a private temporary
directory and point LOG_CFG at it before pyswarms is imported and before every optimiser is
constructed; pyswarms' own INFO chatter is set to WARNING.

Idle vehicles (``every_vehicle_busy``, our rule, applied by planner.mission.outer_loop on tall
scenes by
default, ``AllocationParams.every_vehicle_busy``): with at least as many tasks as vehicles, no
vehicle is left without a task; see the function.
"""

from __future__ import annotations

import atexit
import logging
import math
import os
import shutil
import tempfile
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray, row_norms
from planner.errors import PlanningError
from planner.params import AllocationParams

log = logging.getLogger(__name__)

_EPS = 1e-6
#: with ``AllocationParams.stall_iterations``: a change of the best cost below this fraction of
#: (1 + |cost|) counts as no improvement (pyswarms' ftol; the fitness is of order 1)
STALL_FTOL = 1e-9
_LOG_CFG_TEXT = "version: 1\nincremental: true\n"
_log_cfg_path: str | None = None


def _contain_pyswarms_logging() -> None:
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


# ----------------------------------------------------------------------------- codec

def decode(x: ArrayLike, n_uav: int) -> list[list[int]]:
    """Code vector (n_t,) in (1, n_uav + 1) -> per vehicle the 0-based task indices in order."""
    xs = np.asarray(x, dtype=np.float64).reshape(-1)
    if not np.all(np.isfinite(xs)):
        raise ValueError("decode: codes must be finite")
    veh = np.clip(np.floor(xs).astype(int) - 1, 0, n_uav - 1)
    order = np.lexsort((np.arange(xs.size), xs))
    out: list[list[int]] = [[] for _ in range(n_uav)]
    for j in order:
        out[int(veh[j])].append(int(j))
    return out


def encode(sequences: Sequence[Sequence[int]], n_tasks: int | None = None) -> FloatArray:
    """Per-vehicle task sequences -> code vector; every task must appear exactly once."""
    flat = [t for s in sequences for t in s]
    n = len(flat) if n_tasks is None else n_tasks
    if sorted(flat) != list(range(n)):
        raise ValueError(f"encode: sequences must contain each task 0..{n - 1} exactly once")
    x = np.zeros(n)
    for u, seq in enumerate(sequences):
        for k, t in enumerate(seq):
            x[t] = u + 1 + (k + 1) / (len(seq) + 1)
    return x


# ----------------------------------------------------------------------------- fitness

def _unit_rows(v: FloatArray) -> FloatArray:
    n = row_norms(v)[..., None]  # np.linalg.norm(v, axis=-1, keepdims=True), bit for bit
    return np.divide(v, n, out=np.zeros_like(v), where=n > 1e-9)


def fitness_terms(X: ArrayLike, tasks_xyz: ArrayLike, starts_xyz: ArrayLike,
                  start_dirs: ArrayLike, d_ref_m: float | None = None
                  ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Normalised (beta_max / pi, d_ave / d_ref, d_delta / d_ref) for particles X (P, n_t)."""
    X = np.atleast_2d(np.asarray(X, dtype=np.float64))
    tasks = np.asarray(tasks_xyz, dtype=np.float64)
    starts = np.asarray(starts_xyz, dtype=np.float64)
    dirs = _unit_rows(np.asarray(start_dirs, dtype=np.float64))
    n_uav = starts.shape[0]
    P, n_t = X.shape
    d_ref = d_ref_m if d_ref_m is not None else _default_d_ref(tasks, starts)
    veh = np.clip(np.floor(X).astype(int) - 1, 0, n_uav - 1)
    order = np.argsort(X, axis=1, kind="stable")  # sorts by vehicle, then by code
    vs = np.take_along_axis(veh, order, axis=1)  # (P, n_t)
    pos = tasks[order]  # (P, n_t, 3)
    first = np.ones((P, n_t), dtype=bool)
    first[:, 1:] = vs[:, 1:] != vs[:, :-1]
    prev = np.where(first[..., None], starts[vs], np.roll(pos, 1, axis=1))
    leg = pos - prev
    length = row_norms(leg)
    u = _unit_rows(leg)
    u_prev = np.where(first[..., None], dirs[vs], np.roll(u, 1, axis=1))
    cosb = np.clip(np.sum(u * u_prev, axis=-1), -1.0, 1.0)
    beta = np.where((length > 1e-9) & (row_norms(u_prev) > 0.5),
                    np.arccos(cosb), 0.0)
    beta_max = np.max(beta, axis=1) / math.pi
    d_ave = np.mean(length, axis=1) / d_ref
    # per (particle, vehicle) sums in one bincount (np.add.at is several times slower; both
    # add in index order)
    flat = (np.arange(P)[:, None] * n_uav + vs).reshape(-1)
    seq_len = np.bincount(flat, weights=length.reshape(-1), minlength=P * n_uav).reshape(
        P, n_uav)
    d_delta = (np.max(seq_len, axis=1) - np.min(seq_len, axis=1)) / d_ref
    return beta_max, d_ave, d_delta


def _default_d_ref(tasks: FloatArray, starts: FloatArray) -> float:
    pts = np.vstack([tasks, starts])
    return max(float(np.linalg.norm(np.ptp(pts, axis=0))), 1.0)


def fitness(X: ArrayLike, tasks_xyz: ArrayLike, starts_xyz: ArrayLike, start_dirs: ArrayLike,
            params: AllocationParams | None = None, d_ref_m: float | None = None) -> FloatArray:
    """Eq. 10, normalised, for particles X (P, n_t) -> (P,)."""
    p = params or AllocationParams()
    b, a, d = fitness_terms(X, tasks_xyz, starts_xyz, start_dirs, d_ref_m)
    return np.asarray(p.k4 * b + p.k5 * a + p.k6 * d)


#: the most points (tasks + starts) for which ``SwarmFitness`` builds its (n, n, n) turn table
#: (64: 2 MB); beyond, it evaluates ``fitness`` itself
MAX_TABLE_POINTS = 64


class SwarmFitness:
    """``fitness`` of many particles against fixed tasks and starts, from tables: the same
    values bit for bit (tested against ``fitness``, the reference), for a fraction of the numpy
    calls, which are what the PSO's small swarms (40 particles x 7-12 tasks) cost.

    The points are the tasks (0 .. n_t - 1) then the starts (n_t .. n_t + n_uav - 1). Every leg a
    particle can have goes from point a to point b, and every turn is at b between legs a -> b
    and b -> c (or at a start, from the vehicle's start direction onto the leg start -> c), so
    the leg lengths (n, n), the turn angles (n, n, n) and the start turns (n_uav, n_t) are
    computed once, by the reference's own operations on the same numbers (differences, norms,
    unit rows, 3-term dot products, clip, arccos, the same masks), and a call only decodes and
    gathers; the per-particle mean, bincount sums and extremes are the reference's. With more
    than ``MAX_TABLE_POINTS`` points it calls ``fitness``."""

    def __init__(self, tasks_xyz: FloatArray, starts_xyz: FloatArray, start_dirs: FloatArray,
                 params: AllocationParams, d_ref_m: float) -> None:
        self.tasks = np.asarray(tasks_xyz, dtype=np.float64)
        self.starts = np.asarray(starts_xyz, dtype=np.float64)
        self.dirs_raw = np.asarray(start_dirs, dtype=np.float64)
        self.params = params
        self.d_ref = float(d_ref_m)
        self.n_t, self.n_uav = len(self.tasks), len(self.starts)
        n = self.n_t + self.n_uav
        self.tables = n <= MAX_TABLE_POINTS
        if not self.tables:
            return
        pts = np.vstack([self.tasks, self.starts])
        leg = pts[None, :, :] - pts[:, None, :]  # leg[a, b] = pts[b] - pts[a]
        self.length = np.ascontiguousarray(row_norms(leg))  # (n, n)
        unit = _unit_rows(leg)  # (n, n, 3)
        moves = self.length > 1e-9
        # turn at b: legs a -> b (u_prev = unit[a, b]) and b -> c (u = unit[b, c])
        cos_t = np.clip(np.sum(unit[None, :, :, :] * unit[:, :, None, :], axis=-1), -1.0, 1.0)
        self.turn = np.where(moves[None, :, :] & (row_norms(unit) > 0.5)[:, :, None],
                             np.arccos(cos_t), 0.0)  # (n, n, n): [a, b, c]
        dirs = _unit_rows(self.dirs_raw)
        su = unit[self.n_t:, :self.n_t]  # (n_uav, n_t, 3): start v -> task c
        cos_s = np.clip(np.sum(su * dirs[:, None, :], axis=-1), -1.0, 1.0)
        self.start_turn = np.where(moves[self.n_t:, :self.n_t]
                                   & (row_norms(dirs) > 0.5)[:, None],
                                   np.arccos(cos_s), 0.0)  # (n_uav, n_t)

    def __call__(self, X: FloatArray) -> FloatArray:
        """Eq. 10, normalised, for particles X (P, n_t) -> (P,): ``fitness``'s values."""
        if not self.tables:
            return fitness(X, self.tasks, self.starts, self.dirs_raw, self.params, self.d_ref)
        X = np.atleast_2d(np.asarray(X, dtype=np.float64))
        P, n_t, n_uav = X.shape[0], self.n_t, self.n_uav
        veh = np.clip(np.floor(X).astype(int) - 1, 0, n_uav - 1)
        order = np.argsort(X, axis=1, kind="stable")  # sorts by vehicle, then by code
        vs = np.take_along_axis(veh, order, axis=1)  # (P, n_t)
        first = np.ones((P, n_t), dtype=bool)
        first[:, 1:] = vs[:, 1:] != vs[:, :-1]
        prev = np.where(first, vs + n_t, 0)  # the point each leg starts from
        prev[:, 1:] = np.where(first[:, 1:], prev[:, 1:], order[:, :-1])
        length = self.length[prev, order]
        beta = self.start_turn[vs, order]
        beta[:, 1:] = np.where(first[:, 1:], beta[:, 1:],
                               self.turn[prev[:, :-1], order[:, :-1], order[:, 1:]])
        beta_max = np.max(beta, axis=1) / math.pi
        d_ave = np.mean(length, axis=1) / self.d_ref
        flat = (np.arange(P)[:, None] * n_uav + vs).reshape(-1)
        seq_len = np.bincount(flat, weights=length.reshape(-1), minlength=P * n_uav).reshape(
            P, n_uav)
        d_delta = (np.max(seq_len, axis=1) - np.min(seq_len, axis=1)) / self.d_ref
        p = self.params
        return np.asarray(p.k4 * beta_max + p.k5 * d_ave + p.k6 * d_delta)


def greedy_sequences(tasks_xyz: FloatArray, starts_xyz: FloatArray) -> list[list[int]]:
    """Round-robin nearest-task assignment: a reasonable seed particle."""
    n_uav = starts_xyz.shape[0]
    left = set(range(tasks_xyz.shape[0]))
    cur = starts_xyz.copy()
    seqs: list[list[int]] = [[] for _ in range(n_uav)]
    u = 0
    while left:
        idx = sorted(left)
        j = idx[int(np.argmin(np.linalg.norm(tasks_xyz[idx] - cur[u], axis=1)))]
        seqs[u].append(j)
        cur[u] = tasks_xyz[j]
        left.discard(j)
        u = (u + 1) % n_uav
    return seqs


def allocate(tasks_xyz: ArrayLike, starts_xyz: ArrayLike, start_dirs: ArrayLike,
             params: AllocationParams | None = None, seed: int = 0,
             d_ref_m: float | None = None) -> list[list[int]]:
    """Task sequences per vehicle (0-based task indices) minimising eq. 10 with pyswarms.

    tasks_xyz (n_t, 3), starts_xyz (n_uav, 3) metres ENU, start_dirs (n_uav, 3) start velocity
    directions (any length; zero = at rest). Same inputs and seed -> same result.
    """
    p = params or AllocationParams()
    tasks = np.asarray(tasks_xyz, dtype=np.float64)
    starts = np.asarray(starts_xyz, dtype=np.float64)
    dirs = np.asarray(start_dirs, dtype=np.float64)
    if tasks.ndim != 2 or tasks.shape[1] != 3 or starts.ndim != 2 or starts.shape[1] != 3:
        raise ValueError("allocate: tasks_xyz and starts_xyz must be (n, 3)")
    if dirs.shape != starts.shape:
        raise ValueError(f"allocate: start_dirs must be {starts.shape}, got {dirs.shape}")
    if not (np.all(np.isfinite(tasks)) and np.all(np.isfinite(starts))
            and np.all(np.isfinite(dirs))):
        raise ValueError("allocate: non-finite input")
    n_t, n_uav = tasks.shape[0], starts.shape[0]
    if n_uav < 1:
        raise PlanningError("task allocation needs at least one vehicle")
    if n_t == 0:
        return [[] for _ in range(n_uav)]
    if n_uav == 1 and n_t == 1:
        return [[0]]
    d_ref = d_ref_m if d_ref_m is not None else _default_d_ref(tasks, starts)

    swarm_fitness = SwarmFitness(tasks, starts, dirs, p, d_ref)  # = fitness (tested)

    def cost(X: FloatArray, **_: Any) -> FloatArray:
        return swarm_fitness(X)

    lo, hi = 1.0 + _EPS, n_uav + 1.0 - _EPS
    _contain_pyswarms_logging()
    import pyswarms  # imported only after LOG_CFG is set

    state = np.random.get_state()
    try:
        np.random.seed(seed % (2**32))
        init = np.random.uniform(lo, hi, (p.n_particles, n_t))
        init[0] = np.clip(encode(greedy_sequences(tasks, starts), n_t), lo, hi)
        stall = ({} if p.stall_iterations is None
                 else {"ftol": STALL_FTOL, "ftol_iter": p.stall_iterations})
        opt = pyswarms.single.GlobalBestPSO(
            n_particles=p.n_particles, dimensions=n_t,
            options={"c1": p.c1, "c2": p.c2, "w": p.w},
            bounds=(np.full(n_t, lo), np.full(n_t, hi)), init_pos=init, **stall)
        best_cost, best_pos = opt.optimize(cost, iters=p.iterations, verbose=False)
    finally:
        np.random.set_state(state)
    seqs = decode(np.clip(best_pos, lo, hi), n_uav)
    log.debug("allocation cost %.4f: %s", best_cost, seqs)
    return seqs


def every_vehicle_busy(seqs: list[list[int]], tasks_xyz: FloatArray, starts_xyz: FloatArray
                       ) -> list[list[int]]:
    """Give every vehicle work when there are at least as many tasks as vehicles (our rule;
    the paper's fitness only discourages an idle vehicle through d_delta, weight k6 = 0.1,
    and with few tasks, as on a small tall scene, PSO left one vehicle idle for the whole
    mission). While a vehicle has no task and another has two or more, the task nearest to
    the idle vehicle's start, among those of vehicles with two or more, moves to it; the other
    sequences keep their order. A no-op when every vehicle already has a task. Measured on demo
    (not tall) it made the plan stop on "no progress" at 85 % held-out coverage (92.9 % without),
    hence tall scenes only by default."""
    out = [list(s) for s in seqs]
    while True:
        idle = [u for u, s in enumerate(out) if not s]
        donors = [u for u, s in enumerate(out) if len(s) >= 2]
        if not idle or not donors:
            return out
        u = idle[0]
        pool = [(float(np.linalg.norm(tasks_xyz[t] - starts_xyz[u])), d, t)
                for d in donors for t in out[d]]
        _, d, t = min(pool)
        out[d].remove(t)
        out[u].append(t)
