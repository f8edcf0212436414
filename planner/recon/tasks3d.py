"""Task locations with heights on tall scenes (issue 13, part 3; the paper's map is horizontal).

The paper's loss map (planner.recon.rlm, eq. 9) sums the loss of every surface point within r1
horizontally of a cell, whatever its height, and its tasks are horizontal positions: a vehicle
is "near the task" within d_end = 30 m horizontally. On a structure that is tall for its
footprint (a 96 m tower on 18 x 18 m, a 20 m statue on 5 x 5 m) that gives one task, reached as
soon as a vehicle has taken off next to it, and nothing ever asks a vehicle to climb: measured
before this module, the tower's captures all stayed below 31 m (43 % held-out coverage), the
statue kept one vehicle at work for 387 s and the others for 68 and 104 s.

Tall (``tall_layers``): the buildings' height above the ground exceeds ``RlmParams.tall_aspect``
(2) times the smaller side of their horizontal bounding box, or ``tall_height_factor`` (1.5)
times d_max. demo, school, town and castle are not tall (their aspect is below 0.3 and their
tops below 43 m < 1.5 d_max = 66 m), so they keep the paper's horizontal tasks.

On a tall scene:

- **layers**: the height from the ground to the buildings' top is cut into L equal layers,
  L = max(ceil(height / ``task_layer_m``), N_uav) (16 m: about the height a facade image covers
  from 15-20 m away; at least one layer per vehicle, so that a small tall figure still gives
  every vehicle a task of its own, and the vehicles work at different heights, which also keeps
  them apart);
- **loss per layer**: eq. 9 on the same r0 grid over the surface points of that layer only
  (planner.recon.rlm.loss_map with one common extent), a (L, N_x, N_y) map;
- **selection**: the paper's greedy rule on all (layer, cell) pairs, highest loss first, N_t
  at most; a pair is taken when no task already taken in the *same layer* is within d_max
  horizontally (the paper's spacing, per layer), so one column may hold a task per layer;
- **height**: the loss-weighted mean height of the layer's points within r1 of the cell, plus
  ``task_height_offset_m`` (4 m: the camera looks down, 20 deg at its flattest; from 12 m away
  the image centre is 4.4 m below the camera), clipped to the candidates' height range;
- the search (planner.search.hybrid_astar) climbs towards a task's height and counts it reached
within
  ``z_tolerance_m`` vertically: half a layer, at least one lattice spacing (so a lattice level
  always lies within it);
- **stopping** (``stop_coverage``): the coverage target must hold on the structure's own
  samples too, not only on all samples. The samples include the ground within 15 m of a
  building (SamplingParams.ground_margin_m), which is three quarters of the statue's samples:
  the paper's 92 % was met with the figure above 14 m at 7 % (held-out), the whole scene at
  90 % held-out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.params import PlannerParams
from planner.recon.rlm import loss_map


@dataclass(frozen=True)
class TaskLayers:
    """edges_z_m: (L + 1,) ascending layer boundaries, metres ENU; z_tolerance_m: how close in
    height a search must come to a layered task; z_range_m: (lo, hi) the candidates' heights."""

    edges_z_m: FloatArray
    z_tolerance_m: float
    z_range_m: tuple[float, float]

    @property
    def n_layers(self) -> int:
        return len(self.edges_z_m) - 1


def is_tall(scene: Any, params: PlannerParams, d_max_m: float) -> bool:
    """The tall-scene rule of the module docstring."""
    rlm = params.rlm
    b = scene.buildings_mesh
    if rlm.tall_aspect is None or len(b.faces) == 0:
        return False
    lo, hi = np.asarray(b.bounds, dtype=np.float64)
    height = float(hi[2]) - float(scene.ground_z_m)
    side = float(min(hi[0] - lo[0], hi[1] - lo[1]))
    return height > rlm.tall_aspect * side or height > rlm.tall_height_factor * d_max_m


def tall_layers(scene: Any, params: PlannerParams, d_max_m: float, n_uavs: int,
                candidates: ArrayLike, lattice_spacing_m: float) -> TaskLayers | None:
    """The task layers of a tall scene, or None when it is not tall. candidates: (m, 3)."""
    if not is_tall(scene, params, d_max_m):
        return None
    ground = float(scene.ground_z_m)
    top = float(np.asarray(scene.buildings_mesh.bounds)[1, 2])
    n = max(math.ceil((top - ground) / params.rlm.task_layer_m), n_uavs, 1)
    edges = np.linspace(ground, top, n + 1)
    cz = np.asarray(candidates, dtype=np.float64)[:, 2]
    tol = max((top - ground) / n / 2.0, float(lattice_spacing_m))
    return TaskLayers(edges, tol, (float(cz.min()), float(cz.max())))


def layered_tasks(samples: Any, h_prime: ArrayLike, params: PlannerParams, d_max_m: float,
                  n_tasks: int, layers: TaskLayers) -> tuple[FloatArray, FloatArray]:
    """Tasks with heights (module docstring): (positions (k, 3) metres ENU, losses (k,)),
    k <= n_tasks, highest loss first. samples: has ``points`` (n, 3); h_prime: (n,)."""
    pts = np.asarray(samples.points, dtype=np.float64)
    hp = np.asarray(h_prime, dtype=np.float64)
    wts = np.clip(params.recon.h_max - hp, 0.0, None)
    ext = np.stack([pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)])
    edges = layers.edges_z_m
    layer = np.clip(np.searchsorted(edges, pts[:, 2], side="right") - 1, 0, layers.n_layers - 1)
    maps = []
    lm = None
    for k in range(layers.n_layers):
        sel = layer == k
        lm = loss_map(SimpleNamespace(points=pts[sel]), hp[sel], params.rlm, params.recon,
                      d_max_m, extent_xy=ext)
        maps.append(lm.values)
    assert lm is not None
    vals = np.stack(maps)  # (L, nx, ny)
    centres = lm.cell_centres().reshape(-1, 2)
    per_layer = centres.shape[0]
    flat = vals.ravel()
    chosen: list[tuple[int, int]] = []  # (layer, cell)
    for idx in np.argsort(-flat, kind="stable"):
        if len(chosen) >= n_tasks or flat[idx] <= 0:
            break
        k, c = divmod(int(idx), per_layer)
        near = [cc for kk, cc in chosen if kk == k]
        if near and np.any(np.linalg.norm(centres[near] - centres[c], axis=1) <= d_max_m):
            continue
        chosen.append((k, c))
    out = np.zeros((len(chosen), 3))
    losses = np.zeros(len(chosen))
    lo, hi = layers.z_range_m
    for t, (k, c) in enumerate(chosen):
        sel = (layer == k) & (np.linalg.norm(pts[:, :2] - centres[c], axis=1) <= lm.r1_m)
        w = wts[sel]
        zbar = float(np.sum(w * pts[sel, 2]) / np.sum(w)) if np.sum(w) > 0 else float(
            0.5 * (edges[k] + edges[k + 1]))
        z = float(np.clip(zbar + params.rlm.task_height_offset_m, lo, hi))
        out[t] = (centres[c, 0], centres[c, 1], z)
        losses[t] = flat[k * per_layer + c]
    return out, losses


def stop_coverage(recon: Any, samples: Any, layers: TaskLayers | None) -> float:
    """The coverage the planner's stopping rule compares with the target: the paper's fraction
    of samples with h' >= good_h; on a tall scene the lower of it and the same fraction over
    the non-ground samples (``samples.is_ground`` False)."""
    cov = float(recon.coverage_fraction())
    if layers is None:
        return cov
    bld = ~np.asarray(samples.is_ground, dtype=bool)
    if not bld.any():
        return cov
    hp = np.asarray(recon.h_prime)[bld]
    return min(cov, float(np.count_nonzero(hp >= recon.params.good_h) / len(hp)))
