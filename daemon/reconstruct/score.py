"""The paper's reconstruction metrics against the true mesh: Error 90 / 95 and Completeness.

- **Error p** (p = 90, 95): the p-th percentile of the distance from each reconstructed point to
  the true surface (the scene mesh, ground included). Also the mean and median.
- **Completeness at d**: the share of true-surface samples that have a reconstructed point within
  ``d``. The samples are the planner's rules (``planner.scene.sampling``: area-weighted, seeded;
  hidden
  faces dropped; ground kept within ``ground_margin_m`` of a building) at
  ``ScoreParams.samples_per_m2``.
- **Thresholds** scaled to our GSD: the paper uses 0.02 / 0.05 / 0.075 m at its scale; we use
  ``thresholds_gsd`` (2 / 5 / 7.5) times the photos' GSD at the planner's ``d_max`` (1.2 cm/px at
  full resolution, so 4.8 cm/px at scale 0.25: 9.6 / 24 / 36 cm). The paper's ratio between its
  thresholds is kept, and the smallest is two pixels of the coarsest photo the plan allows.
- **Per building**: a building is a connected component of the non-ground faces; a ground sample
  or a point nearest to ground belongs to the nearest building (horizontally) within the
  ground margin, else to the "ground" entry only in the overall figures.

Distance to the surface (exact): the distance to the nearest of a set of surface probe points
(random samples, vertices, centroids) bounds it from above; every face whose bounding box is
nearer than that bound is a candidate, and the distance is the exact point-triangle distance to
the nearest candidate (``trimesh.triangles.closest_point``). The scored cloud is subsampled
(seeded) to ``ScoreParams.max_error_points`` for the error percentiles; completeness uses every
point.

Array contracts: points (n, 3) metres ENU; distances (n,) metres.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from daemon.reconstruct.params import ScoreParams
from planner.arrays import FloatArray, IntArray
from planner.params import SamplingParams
from planner.recon import face_buildings
from planner.scene import Scene, sample_surface

GROUND = -1  # building id of ground faces (planner.recon.NO_GROUP, whose numbering this is)
_PAIR_BUDGET = 4_000_000  # point x face box tests per chunk
_MAX_PROBES = 200_000


def building_ids(scene: Scene) -> IntArray:
    """(F,) building id of every face of ``scene.mesh`` (connected non-ground components, in
    order of their first face), ``GROUND`` for ground faces: the planner's own numbering
    (``planner.recon.face_buildings``, its surface groups), so a building is the same one in
    the plan's group report and in the reconstruction's score."""
    return face_buildings(scene)


class SurfaceDistance:
    """Exact distance from points to a mesh (see the module docstring)."""

    def __init__(self, mesh: trimesh.Trimesh, probe_spacing_m: float = 0.5) -> None:
        self.mesh = mesh
        self._tris = np.asarray(mesh.triangles, dtype=np.float64)
        self._lo = self._tris.min(axis=1)
        self._hi = self._tris.max(axis=1)
        n = int(min(_MAX_PROBES, math.ceil(float(mesh.area) / probe_spacing_m**2)))
        pts, _ = trimesh.sample.sample_surface(mesh, max(n, 1), seed=7)
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        self._probe_tree = cKDTree(np.vstack([np.asarray(pts), verts,
                                              np.asarray(mesh.triangles_center)]))

    def query(self, points: FloatArray) -> tuple[FloatArray, IntArray]:
        """(n,) distance in metres and (n,) nearest face of each point."""
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        dist = np.empty(len(pts))
        face = np.empty(len(pts), dtype=np.int64)
        n_faces = len(self._tris)
        chunk = max(1, _PAIR_BUDGET // max(n_faces, 1))
        for s in range(0, len(pts), chunk):
            p = pts[s:s + chunk]
            upper, _ = self._probe_tree.query(p)  # a surface point: an upper bound
            # distance from each point to each face's bounding box: a lower bound
            gap = np.maximum(self._lo[None] - p[:, None], 0.0) + \
                np.maximum(p[:, None] - self._hi[None], 0.0)
            lower = np.sqrt(np.einsum("ijk,ijk->ij", gap, gap))
            pi, fi = np.nonzero(lower <= upper[:, None] + 1e-9)
            cp = trimesh.triangles.closest_point(self._tris[fi], p[pi])
            d = np.linalg.norm(cp - p[pi], axis=1)
            best = np.full(len(p), np.inf)
            np.minimum.at(best, pi, d)
            win = d <= best[pi]
            bf = np.zeros(len(p), dtype=np.int64)
            bf[pi[win]] = fi[win]
            dist[s:s + chunk] = best
            face[s:s + chunk] = bf
        return dist, face


@dataclass
class TruthSamples:
    """True-surface samples for completeness: points (n, 3), building (n,) id (GROUND when no
    building is within the margin)."""

    points: FloatArray
    building: IntArray


def truth_samples(scene: Scene, params: ScoreParams, face_building: IntArray) -> TruthSamples:
    sp = SamplingParams(density_per_m2=params.samples_per_m2, seed=params.sample_seed,
                        ground_margin_m=params.ground_margin_m)
    s = sample_surface(scene, sp)
    b = face_building[s.face_index]
    return TruthSamples(s.points, _ground_to_building(s.points, b, face_building, scene,
                                                      params.ground_margin_m))


def _ground_to_building(points: FloatArray, b: IntArray, face_building: IntArray, scene: Scene,
                        margin_m: float) -> IntArray:
    """Ground entries of ``b`` set to the horizontally nearest building within ``margin_m``."""
    out = b.copy()
    g = np.flatnonzero(out == GROUND)
    if g.size == 0 or (face_building == GROUND).all():
        return out
    bf = np.flatnonzero(face_building != GROUND)
    cent = np.asarray(scene.mesh.triangles_center)[bf]
    # building faces can be large: probe them with vertices and centroids
    tri = np.asarray(scene.mesh.triangles)[bf]
    probe = np.vstack([cent, tri[:, 0], tri[:, 1], tri[:, 2],
                       (tri[:, 0] + tri[:, 1]) / 2, (tri[:, 1] + tri[:, 2]) / 2,
                       (tri[:, 2] + tri[:, 0]) / 2])
    lab = np.tile(face_building[bf], 7)
    dist, nn = cKDTree(probe[:, :2]).query(points[g, :2], distance_upper_bound=margin_m)
    ok = np.isfinite(dist)
    out[g[ok]] = lab[nn[ok]]
    return out


@dataclass
class Scores:
    """Overall and per-building metrics (see ``as_dict``)."""

    thresholds_m: tuple[float, ...]
    overall: dict[str, float]
    buildings: dict[int, dict[str, float]] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"thresholds_m": list(self.thresholds_m), "overall": self.overall,
                "buildings": {str(k): v for k, v in self.buildings.items()}}


def thresholds_m(params: ScoreParams, gsd_m: float) -> tuple[float, ...]:
    """The completeness thresholds in metres for photos of GSD ``gsd_m`` (see the docstring)."""
    return tuple(float(t * gsd_m) for t in params.thresholds_gsd)


def _metrics(err: FloatArray, comp_dist: FloatArray, thr: tuple[float, ...]) -> dict[str, float]:
    out: dict[str, float] = {"n_points": float(err.size), "n_truth": float(comp_dist.size)}
    if err.size:
        out.update(error_90_m=float(np.percentile(err, 90)),
                   error_95_m=float(np.percentile(err, 95)), error_mean_m=float(err.mean()),
                   error_median_m=float(np.median(err)))
    else:
        out.update(error_90_m=math.nan, error_95_m=math.nan, error_mean_m=math.nan,
                   error_median_m=math.nan)
    for t in thr:
        out[f"completeness_{t:.3f}"] = float((comp_dist <= t).mean()) if comp_dist.size else 0.0
    return out


@dataclass
class Evaluation:
    """Scores with the per-point figures the pictures need: ``point_error_m`` (k,) for the
    reconstructed points ``scored_points`` (k, 3) (the subsample the errors were taken on),
    ``truth`` and ``truth_dist_m`` (m,) distance from each true sample to the nearest
    reconstructed point (inf when there is none or it is beyond 4x the largest threshold)."""

    scores: Scores
    scored_points: FloatArray
    point_error_m: FloatArray
    truth: TruthSamples
    truth_dist_m: FloatArray


def evaluate(scene: Scene, points: FloatArray, gsd_m: float,
             params: ScoreParams | None = None,
             only_buildings: set[int] | None = None) -> Evaluation:
    """Score a reconstructed cloud ``points`` (n, 3) against ``scene``'s mesh; with
    ``only_buildings``, over those buildings (their points, their truth samples) only."""
    params = params if params is not None else ScoreParams()
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    thr = thresholds_m(params, gsd_m)
    fb = building_ids(scene)
    truth = truth_samples(scene, params, fb)
    if len(pts) > params.max_error_points:
        rng = np.random.default_rng(params.sample_seed)
        sel = np.sort(rng.choice(len(pts), params.max_error_points, replace=False))
    else:
        sel = np.arange(len(pts))
    err, face = SurfaceDistance(scene.mesh).query(pts[sel]) if len(pts) else (
        np.zeros(0), np.zeros(0, dtype=np.int64))
    if len(pts):
        tdist, _ = cKDTree(pts).query(truth.points, distance_upper_bound=max(thr) * 4)
    else:
        tdist = np.full(len(truth.points), np.inf)
    p_build = _ground_to_building(pts[sel], fb[face], fb, scene, params.ground_margin_m)
    if only_buildings is not None:
        keep_b = sorted(only_buildings)
        pm = np.isin(p_build, keep_b)
        tm = np.isin(truth.building, keep_b)
        err, p_build, sel = err[pm], p_build[pm], sel[pm]
        truth = TruthSamples(truth.points[tm], truth.building[tm])
        tdist = tdist[tm]
    scores = Scores(thr, _metrics(err, tdist, thr))
    for b in np.unique(truth.building[truth.building != GROUND]):
        scores.buildings[int(b)] = _metrics(err[p_build == b], tdist[truth.building == b], thr)
    return Evaluation(scores, pts[sel], err, truth, tdist)
