"""One round's work list inside planner.mission.outer_loop: its task locations (the RLM's, one
loss map per height layer on a tall scene, a surface group's, or the "uniform tasks" ablation's)
and each vehicle's task sequence (PSO allocation, a surface group's earliest-arrival rule, or the
"random allocation" ablation's).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from planner.arrays import FloatArray
from planner.mission.track import Track
from planner.params import PlannerParams
from planner.scene.scene import Scene

if TYPE_CHECKING:
    from planner.mission.group_rule import GroupRule
    from planner.mission.prep import Prepared
    from planner.recon.tasks3d import TaskLayers


def round_task_points(scene: Scene, prep: Prepared, params: PlannerParams,
                      layers: TaskLayers | None, group_round: GroupRule | None, n_tasks: int,
                      task_z_m: float, seed: int, rnd: int) -> FloatArray:
    """The round's task locations, (n, 3) metres ENU (n may be 0: none left on the loss map).

    ``group_round``: the surface group rule when this round serves its groups (its tasks, and
    its gain rule in ``prep.params`` for the round). Horizontal tasks (the paper's: no tall-scene
    layers, or the uniform ablation) get the height ``task_z_m``."""
    from planner.recon.rlm import loss_map, select_tasks
    from planner.recon.tasks3d import layered_tasks

    sp = params.search
    if group_round is not None:
        tasks, prep.params = group_round.start_round(prep.recon.h_prime, n_tasks)
        return tasks
    d_max = prep.camera.d_max_m
    if sp.task_mode == "uniform":
        tasks_xy = uniform_tasks(scene, n_tasks, np.random.default_rng([seed, rnd]))
    elif layers is not None:
        tasks, _ = layered_tasks(prep.samples, prep.recon.h_prime, params, d_max, n_tasks,
                                 layers)
        return tasks
    else:
        lm = loss_map(prep.samples, prep.recon.h_prime, params.rlm, params.recon, d_max)
        tasks_xy, _ = select_tasks(lm, n_tasks, d_max)
    return np.column_stack([tasks_xy, np.full(len(tasks_xy), task_z_m)]).reshape(-1, 3)


def round_sequences(tracks: list[Track], tasks: FloatArray, params: PlannerParams,
                    layers: TaskLayers | None, group_round: GroupRule | None, seed: int,
                    rnd: int) -> tuple[list[list[int]], FloatArray]:
    """Each vehicle's sequence of task indices for the round, and the tasks ((n, 3) metres ENU:
    a surface group's rule may re-make them), from every vehicle's current end position and
    velocity direction."""
    from planner.alloc.allocation import allocate, every_vehicle_busy

    sp = params.search
    starts = np.array([t.pos for t in tracks])
    dirs = np.array([t.vel if np.linalg.norm(t.vel) > 1e-6 else np.zeros(3) for t in tracks])
    if group_round is not None:  # to the vehicle that arrives first, a pass over each
        return group_round.assign(starts, [t.t_end for t in tracks],
                                  sp.cruise_fraction * params.limits.v_xy_mps)
    if sp.allocation_mode == "random":
        rng = np.random.default_rng([seed, rnd, 1])
        owner = rng.integers(0, len(tracks), size=len(tasks))
        order = rng.permutation(len(tasks))
        return [[int(i) for i in order if owner[i] == v] for v in range(len(tracks))], tasks
    seqs = allocate(tasks, starts, dirs, params.allocation, seed + rnd)
    busy = params.allocation.every_vehicle_busy
    if layers is not None if busy is None else busy:  # no vehicle idle (tall scenes)
        seqs = every_vehicle_busy(seqs, tasks, starts)
    return seqs, tasks


def uniform_tasks(scene: Scene, n: int, rng: np.random.Generator) -> FloatArray:
    """Ablation "uniform tasks": n points on a regular grid over the buildings' footprint,
    shifted by a random fraction of a cell each round. (n, 2)."""
    b = np.asarray(scene.buildings_mesh.bounds if len(scene.buildings_mesh.faces)
                   else scene.bounds_m)
    span = b[1, :2] - b[0, :2]
    nx = max(1, round(math.sqrt(n * span[0] / max(span[1], 1e-9))))
    ny = max(1, math.ceil(n / nx))
    gx, gy = np.meshgrid((np.arange(nx) + rng.uniform()) / nx, (np.arange(ny) + rng.uniform())
                         / ny, indexing="ij")
    pts = b[0, :2] + np.column_stack([gx.ravel(), gy.ravel()]) * span
    return np.asarray(pts[rng.permutation(len(pts))[:n]])


__all__ = ["round_sequences", "round_task_points", "uniform_tasks"]
