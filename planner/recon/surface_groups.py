"""Surface groups: one building's surface facing one way (not in the paper; our rule).

The paper's stop test counts covered samples over the whole scene, so a small surface can stay
unseen while the scene reaches its target: on demo the tower's roof is 27 of the planner's 3189
samples (0.8 %), and no photo of the default plan saw it (docs/benchmarks.md, "Where ours loses
demo building 1 to TSP"). planner.mission.group_rule asks every group to be covered too; this
module defines the groups and what can be seen of them.

- **building**: a connected component of the non-ground faces, numbered by first face (the
  rule of daemon.reconstruct.score.building_ids, so ids match the reconstruction bench's
  ``--buildings``); ground samples belong to no group (label -1);
- **orientation** of a sample's outward normal n: "up" (roofs) when n_z > ``group_up_min_nz``
  (0.5: slopes under 60 deg), "down" (eaves, overhangs) when n_z < -``group_up_min_nz``, else a
  wall, in one of ``group_wall_sectors`` equal sectors of the normal's azimuth (ENU, counter-
  clockwise from east), the first centred on east: with 4, "E", "N", "W", "S";
- a group: the samples of one (building, orientation) pair; empty pairs are not groups.

Reachability (``reachable_share``): a sample is reachable when at least ``min_views`` usable
candidate viewpoints see it: within d_max, incidence under the camera's limit, the segment not
blocked by the mesh (the visibility rules of planner.recon.visibility, same normal offset) and
inside the image rectangle of at least one direction of the camera's discrete set (so within
its pitch limits). Exact over every usable candidate within d_max of the group.

Array contracts: samples as planner.scene.sampling.SurfaceSamples (points (n, 3) metres ENU,
normals (n, 3) unit, face_index (n,), is_ground (n,)); candidates (m, 3) metres ENU.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy.spatial import cKDTree

from planner.arrays import BoolArray, FloatArray, IntArray
from planner.params import ReconParams
from planner.recon.camera import Camera
from planner.recon.occlusion import Occlusion

NO_GROUP = -1
UP, DOWN = 0, 1  # orientation classes; walls are 2 + sector
_PAIR_CHUNK = 200_000  # (candidate, sample) pairs per FOV / ray-cast batch
_NORMAL_OFFSET_M = 0.05  # ray end point off the surface (planner.recon.visibility's default)


def face_buildings(scene: Any) -> IntArray:
    """(F,) building id of every face of ``scene.mesh`` (connected non-ground components,
    numbered by first face), NO_GROUP for ground faces."""
    ground = np.asarray(scene.ground_faces, dtype=bool)
    ids = np.full(len(scene.mesh.faces), NO_GROUP, dtype=np.int64)
    b_faces = np.flatnonzero(~ground)
    if b_faces.size == 0:
        return ids
    sub = trimesh.Trimesh(scene.mesh.vertices, scene.mesh.faces[b_faces], process=False)
    sub.merge_vertices()
    labels = trimesh.graph.connected_component_labels(sub.face_adjacency, node_count=len(b_faces))
    _, first = np.unique(labels, return_index=True)
    remap = np.empty(first.size, dtype=np.int64)
    remap[np.argsort(first)] = np.arange(first.size)
    ids[b_faces] = remap[labels]
    return ids


def orientation_names(n_sectors: int) -> list[str]:
    """Names of the orientation classes: up, down, then the wall sectors."""
    if n_sectors == 4:
        walls = ["wall E", "wall N", "wall W", "wall S"]
    else:
        walls = [f"wall {round(k * 360 / n_sectors):d} deg" for k in range(n_sectors)]
    return ["up", "down", *walls]


def orientation_of(normals: ArrayLike, up_min_nz: float, n_sectors: int) -> IntArray:
    """(n,) orientation class of each unit normal (n, 3): UP, DOWN or 2 + wall sector."""
    nrm = np.asarray(normals, dtype=np.float64)
    az = np.arctan2(nrm[:, 1], nrm[:, 0])  # ENU, counter-clockwise from east
    width = 2 * math.pi / n_sectors
    sector = np.floor((az + width / 2) / width).astype(np.int64) % n_sectors
    out = 2 + sector
    out[nrm[:, 2] > up_min_nz] = UP
    out[nrm[:, 2] < -up_min_nz] = DOWN
    return np.asarray(out, dtype=np.int64)


@dataclass(frozen=True)
class SurfaceGroups:
    """label: (n,) group of each sample (NO_GROUP: ground); per group g: building (G,),
    orientation (G,) class, name (G,) e.g. "building 1 up", size (G,) samples."""

    label: IntArray
    building: IntArray
    orientation: IntArray
    name: tuple[str, ...]
    size: IntArray

    @property
    def n_groups(self) -> int:
        return len(self.size)

    def members(self, g: int) -> IntArray:
        """Sample indices of group g, ascending."""
        return np.flatnonzero(self.label == g)

    def coverage(self, h_prime: ArrayLike, good_h: float) -> FloatArray:
        """(G,) share of each group's samples with h' >= good_h (h_prime: (n,))."""
        hp = np.asarray(h_prime, dtype=np.float64)
        lab = self.label
        inside = lab >= 0
        good = np.bincount(lab[inside], weights=(hp[inside] >= good_h).astype(np.float64),
                           minlength=self.n_groups)
        return np.asarray(good / np.maximum(self.size, 1), dtype=np.float64)


def surface_groups(scene: Any, samples: Any, params: ReconParams) -> SurfaceGroups:
    """The groups of a scene's samples (module docstring)."""
    fb = face_buildings(scene)
    b = fb[np.asarray(samples.face_index, dtype=np.int64)]
    b[np.asarray(samples.is_ground, dtype=bool)] = NO_GROUP
    o = orientation_of(samples.normals, params.group_up_min_nz, params.group_wall_sectors)
    n_cls = 2 + params.group_wall_sectors
    key = np.where(b >= 0, b * n_cls + o, -1)
    keys, inverse = np.unique(key, return_inverse=True)
    inverse = inverse.ravel()
    label = np.full(len(key), NO_GROUP, dtype=np.int64)
    valid = keys >= 0
    new_id = np.cumsum(valid) - 1
    has = key >= 0
    label[has] = new_id[inverse[has]]
    gkeys = keys[valid]
    names = orientation_names(params.group_wall_sectors)
    return SurfaceGroups(label, gkeys // n_cls, gkeys % n_cls,
                         tuple(f"building {k // n_cls} {names[k % n_cls]}" for k in gkeys),
                         np.bincount(label[label >= 0], minlength=len(gkeys)).astype(np.int64))


def reachable_share(points: ArrayLike, normals: ArrayLike, candidates: ArrayLike,
                    camera: Camera, occlusion: Occlusion, min_views: int,
                    cos_min: float | None = None,
                    d_max_m: float | None = None) -> tuple[float, BoolArray]:
    """(share, reachable (n,)) of one group's samples (points, normals: (n, 3)) that at least
    ``min_views`` of the candidates (m, 3) see (module docstring); cos_min: cos of the
    incidence limit (None: the camera's; the planner's visibility's when it counts a tighter
    one, planner.recon.visibility.counted_cos_min); d_max_m: the range (None: the camera's
    d_max; the planner's visibility's when it counts a shorter one, counted_range_m)."""
    pts = np.asarray(points, dtype=np.float64)
    nrm = np.asarray(normals, dtype=np.float64)
    cands = np.asarray(candidates, dtype=np.float64)
    n = len(pts)
    if n == 0 or len(cands) == 0:
        return 0.0, np.zeros(n, dtype=bool)
    cos_lim = camera.cos_max_incidence if cos_min is None else float(cos_min)
    range_m = camera.d_max_m if d_max_m is None else float(d_max_m)
    centre = pts.mean(axis=0)
    radius = float(np.linalg.norm(pts - centre, axis=1).max())
    near = np.asarray(cKDTree(cands).query_ball_point(centre, range_m + radius),
                      dtype=np.int64)
    views = np.zeros(n, dtype=np.int64)
    targets = pts + _NORMAL_OFFSET_M * nrm
    # candidate-major pairs, chunked: a whole candidate's pairs stay in one chunk
    per = max(1, _PAIR_CHUNK // n)
    for s in range(0, len(near), per):
        c = cands[near[s:s + per]]
        off = pts[None, :, :] - c[:, None, :]  # (k, n, 3) sample - camera
        dist = np.linalg.norm(off, axis=2)
        cos_inc = -np.einsum("knj,nj->kn", off, nrm) / np.maximum(dist, 1e-9)
        ok = (dist <= range_m) & (cos_inc > cos_lim)
        ci, si = np.nonzero(ok)
        if ci.size == 0:
            continue
        in_fov = camera.in_fov_offsets_all(off[ci, si]).any(axis=0)
        ci, si = ci[in_fov], si[in_fov]
        if ci.size == 0:
            continue
        seen = ~occlusion.blocked(c[ci], targets[si])
        np.add.at(views, si[seen], 1)
    reach = views >= min_views
    return float(np.count_nonzero(reach) / n), reach


__all__ = ["DOWN", "NO_GROUP", "UP", "SurfaceGroups", "face_buildings", "orientation_names",
           "orientation_of", "reachable_share", "surface_groups"]
