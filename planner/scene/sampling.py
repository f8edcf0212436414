"""Surface samples S (paper 3, "preliminary preparation"): area-weighted points with outward
normals.

Rules (documented defaults in ``SamplingParams``):

- points are drawn uniformly by area (``trimesh.sample.sample_surface``, seeded) over the faces;
  by density (``density_per_m2``, default 0.35 per m^2, one per ~1.7 x 1.7 m) the expected
  count is density x area of the sampled surface; with ``count`` exactly that many are returned;
- hidden samples are dropped: a sample whose point, moved ``hidden_probe_m`` off the surface
  along its normal, is inside solid (``planner.scene.space.solid_inside``): bottom faces standing on
  the ground, the ground under a building, faces inside another body (a wall end inside a tower);
- open ground farther than ``ground_margin_m`` (horizontally) from every building is dropped
  (``None`` keeps all ground); the distance is measured to a dense set of building surface points;
- normals are the faces' normals, outward because ``planner.scene.mesh_io`` orients every body on
load
  (built-in scenes are built outward); ground normals are turned to point up in any case.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from planner.arrays import BoolArray, FloatArray, IntArray
from planner.params import SamplingParams
from planner.scene.scene import Scene
from planner.scene.space import solid_inside, surface_lattice

_BATCH_MIN = 4096
_MAX_ROUNDS = 64  # count mode: sampling rounds before giving up (surface nearly all hidden)


@dataclass
class SurfaceSamples:
    """points (n, 3) metres ENU; normals (n, 3) unit outward; face_index (n,) into scene.mesh
    faces; is_ground (n,) bool."""

    points: FloatArray
    normals: FloatArray
    face_index: IntArray
    is_ground: BoolArray

    def __len__(self) -> int:
        return len(self.points)

    def subset(self, idx: IntArray | BoolArray) -> SurfaceSamples:
        return SurfaceSamples(self.points[idx], self.normals[idx], self.face_index[idx],
                              self.is_ground[idx])


class _Sampler:
    def __init__(self, scene: Scene, params: SamplingParams) -> None:
        self.scene = scene
        self.params = params
        mesh = scene.mesh
        self.mesh = mesh
        self.ground = scene.ground_faces
        normals = np.asarray(mesh.face_normals, dtype=np.float64).copy()
        flip = self.ground & (normals[:, 2] < 0)
        normals[flip] *= -1.0
        self.normals = normals
        self.area = np.asarray(mesh.area_faces, dtype=np.float64)
        self.rng = np.random.default_rng(params.seed)
        self._tree: cKDTree | None = None
        self.no_buildings = bool(self.ground.all())
        if params.ground_margin_m is not None and not self.no_buildings:
            bmesh = trimesh.Trimesh(mesh.vertices, mesh.faces[~self.ground], process=False)
            pts = np.concatenate(list(surface_lattice(bmesh, max(1.0, params.ground_margin_m / 4))))
            self._tree = cKDTree(pts[:, :2])

    def draw(self, n: int) -> SurfaceSamples:
        """n area-weighted draws, then the hidden and far-ground rules (fewer come back)."""
        seed = int(self.rng.integers(0, 2**63 - 1))
        pts, fidx = trimesh.sample.sample_surface(self.mesh, n, face_weight=self.area,
                                                  seed=seed)
        fidx = np.asarray(fidx, dtype=np.int64)
        pts = np.asarray(pts, dtype=np.float64)
        normals = self.normals[fidx]
        is_ground = self.ground[fidx]
        keep = np.ones(len(pts), dtype=bool)
        margin = self.params.ground_margin_m
        if self._tree is not None and margin is not None and is_ground.any():
            g = np.flatnonzero(is_ground)
            dist, _ = self._tree.query(pts[g, :2], distance_upper_bound=margin + 1e-9)
            keep[g[~np.isfinite(dist)]] = False
        cand = np.flatnonzero(keep)
        probe = pts[cand] + self.params.hidden_probe_m * normals[cand]
        hidden = solid_inside(self.mesh, probe, self.scene.ground_z_m, self.params.inside_rays)
        keep[cand[hidden]] = False
        return SurfaceSamples(pts[keep], normals[keep], fidx[keep], is_ground[keep])


def sample_surface(scene: Scene, params: SamplingParams) -> SurfaceSamples:
    """Surface samples of ``scene`` by ``params`` (see the module docstring). Deterministic for a
    given scene and ``params.seed``."""
    sampler = _Sampler(scene, params)
    total_area = float(sampler.area.sum())
    if params.count is None:
        n = max(1, round(params.density_per_m2 * total_area))
        return sampler.draw(n)
    want = params.count
    parts: list[SurfaceSamples] = []
    got = 0
    batch = max(_BATCH_MIN, want)
    for _ in range(_MAX_ROUNDS):
        s = sampler.draw(batch)
        parts.append(s)
        got += len(s)
        if got >= want:
            break
        rate = max(len(s) / batch, 0.01)
        batch = max(_BATCH_MIN, int((want - got) / rate * 1.2))
    merged = SurfaceSamples(
        np.concatenate([p.points for p in parts]), np.concatenate([p.normals for p in parts]),
        np.concatenate([p.face_index for p in parts]),
        np.concatenate([p.is_ground for p in parts]))
    return merged.subset(np.arange(min(want, len(merged))))
