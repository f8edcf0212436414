"""delta(s, v): which surface samples a viewpoint sees (paper eq. 5, "visibility function").

A sample ``s`` (with outward unit normal ``n``) is visible from a camera at ``v`` looking in
direction (yaw, pitch) when all of these hold:

1. ``|v - s| <= d_max`` (``Camera.d_max_m``);
2. the incidence angle between ``n`` and ``v - s`` is under ``max_incidence_deg`` (85 deg):
   ``n . (v - s) / |v - s| > cos(85 deg)``; this also rejects back faces. The planner's own
   visibility can use a tighter limit, ``ReconParams.count_max_incidence_deg`` (off by default;
   issue 15: the dense stage measures a wall poorly from views more grazing than about 60 deg,
   so with it a view counts towards a sample's h, and so its coverage, the capture gain, the
   group rule, floors and pruning guards and the search's c, only within that angle; the photos'
   images, the yardstick and the reconstruction keep the camera's 85 deg). Likewise test 1 can
   use a shorter range, ``ReconParams.count_max_distance_m`` (off by default; issue 15, h-near15:
   the farther camera of a stereo pair sets the depth error, so with it a view counts only
   within that distance; h's distance term w3 keeps the camera's d_max);
3. the segment from the camera to ``s`` is not blocked by the mesh;
4. ``s`` projects inside the image rectangle (``Camera.in_fov``).

1 to 3 do not depend on the view direction: ``candidates_visible(pos)`` computes them once per
position and caches the result (a bounded LRU keyed by the position rounded to a millimetre, plus
an unbounded compact CSR table for positions given to ``precompute``, plus every set ray-cast so
far as int32 under its position's exact bytes, up to ``store_max_indices``, so an evicted
position is never ray-cast twice); ``visible`` adds 4.

Occlusion (3) is tested by ray casting with embree (``embreex``, the engine trimesh uses when it is
installed): one ray per (camera, sample) pair from the camera towards the sample's end point moved
``normal_offset_m`` (5 cm) off the surface along its normal, with the ray's far limit at that end
point, and embree's "occluded" query. The offset keeps the sample's own face (and a coplanar
neighbour) from counting as a blocker; a blocker thinner than the offset in front of the sample is
not seen (documented tolerance). Embree is float32, so the mesh is shifted to its own bounding-box
minimum first. Without embreex the same test falls back to trimesh's (much slower) ray engine.

Modules: this one keeps the caches and answers the queries; the batch pass of tests 1 to 3 is
``planner.recon.visible_pairs``; ``reference_visible`` is the obviously correct version
(``planner.recon.visibility_reference``: plain per-sample loops and a numpy Moller-Trumbore
segment/triangle test against every triangle); the tests compare the two.
"""

from __future__ import annotations

import logging
import math
import threading
from collections import OrderedDict
from dataclasses import dataclass
from typing import Literal, Protocol

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from planner.arrays import Float32Array, FloatArray, Int32Array, IntArray
from planner.recon.camera import Camera, _points, _position
from planner.recon.occlusion import Occlusion
from planner.recon.visibility_reference import reference_visible
from planner.recon.visible_pairs import VisiblePairs

log = logging.getLogger(__name__)

_KERNEL_READY: tuple[Literal["C"], Literal["A"], Literal["W"]] = ("C", "A", "W")


def counted_cos_min(camera: Camera, max_incidence_deg: float | None) -> float:
    """cos of the incidence limit of test 2: the camera's ``max_incidence_deg``, or
    ``max_incidence_deg`` when given and tighter (``ReconParams.count_max_incidence_deg``: the
    views that count towards a sample's reconstructability, planner.recon.visibility)."""
    if max_incidence_deg is None:
        return camera.cos_max_incidence
    if not 0.0 < max_incidence_deg <= 90.0:
        raise ValueError(f"max_incidence_deg must be in (0, 90], got {max_incidence_deg!r}")
    return max(camera.cos_max_incidence, math.cos(math.radians(max_incidence_deg)))


def counted_range_m(camera: Camera, max_distance_m: float | None) -> float:
    """The range of test 1: the camera's ``d_max_m``, or ``max_distance_m`` when given and
    shorter (``ReconParams.count_max_distance_m``: the views that count towards a sample's
    reconstructability, planner.recon.visibility)."""
    if max_distance_m is None:
        return camera.d_max_m
    if not max_distance_m > 0.0:
        raise ValueError(f"max_distance_m must be > 0, got {max_distance_m!r}")
    return min(camera.d_max_m, float(max_distance_m))


class SampleSet(Protocol):
    """What visibility needs of ``planner.scene.sampling.SurfaceSamples``."""

    @property
    def points(self) -> FloatArray: ...

    @property
    def normals(self) -> FloatArray: ...


@dataclass(frozen=True)
class VisibleSet:
    """Direction-independent visibility of one position.

    indices: (n,) int64 sample indices, ascending; offsets: (n, 3) float32 ``s - v`` (metres);
    dist_m: (n,) float32 ``|s - v|``; cos_incidence: (n,) float32 ``n . (v - s) / |v - s|``.
    """

    pos_enu: FloatArray
    indices: IntArray
    offsets: Float32Array
    dist_m: Float32Array
    cos_incidence: Float32Array

    @property
    def size(self) -> int:
        return int(self.indices.size)


class Visibility:
    """delta(s, v) for one mesh and one sample set. See the module docstring.

    mesh: the scene mesh (metres, plan ENU, local coordinates); samples: points (n, 3) and unit
    outward normals (n, 3); camera: the camera model; max_incidence_deg: a tighter incidence
    limit than the camera's for test 2 (``counted_cos_min``; None: the camera's);
    max_distance_m: a shorter range than the camera's d_max for test 1 (``counted_range_m``;
    None: the camera's).
    """

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        samples: SampleSet,
        camera: Camera,
        cache_size: int = 2048,
        normal_offset_m: float = 0.05,
        ray_batch: int = 500_000,
        grid_subdivision: int = 3,
        store_max_indices: int = 40_000_000,
        workers: int = 1,
        max_incidence_deg: float | None = None,
        max_distance_m: float | None = None,
    ) -> None:
        self.mesh = mesh
        self.camera = camera
        # C-contiguous, aligned, writeable float64 (the compiled kernels' argument type, so
        # they never copy them: planner.search.jit.kernel_array)
        self.points = np.require(_points(samples.points, "samples.points"), None, _KERNEL_READY)
        self.normals = np.require(_points(samples.normals, "samples.normals"), None,
                                  _KERNEL_READY)
        if self.normals.shape != self.points.shape:
            raise ValueError("samples.normals must have the shape of samples.points")
        self.n_samples = int(self.points.shape[0])
        self.normal_offset_m = float(normal_offset_m)
        self.targets = self.points + self.normal_offset_m * self.normals
        self.d_max_m = counted_range_m(camera, max_distance_m)
        self.cos_min = counted_cos_min(camera, max_incidence_deg)
        occ = Occlusion(mesh)
        self.backend = occ.backend
        self.cache_size = int(cache_size)
        self._lru: OrderedDict[tuple[int, int, int], VisibleSet] = OrderedDict()
        self._pre_keys: dict[tuple[int, int, int], int] = {}
        self._pre_indptr = np.zeros(1, dtype=np.int64)
        self._pre_indices = np.zeros(0, dtype=np.int32)
        self._pre_pos = np.zeros((0, 3))
        # every set ray-cast so far, by the exact bytes of its position (``_remembered``)
        self._exact: dict[bytes, Int32Array] = {}
        self._exact_indices = 0
        # the caches are shared by the search's worker thread (planner.search.gain_ahead)
        self._lock = threading.Lock()
        self.store_max_indices = int(store_max_indices)
        self._pairs = VisiblePairs(self.points, self.normals, self.targets, self.d_max_m,
                                   self.cos_min, occ, grid_subdivision, ray_batch, workers)
        self.ray_batch = self._pairs.ray_batch
        self.grid_subdivision = int(grid_subdivision)
        self.workers = self._pairs.workers

    def _visible_pairs(self, positions: FloatArray) -> tuple[Int32Array, Int32Array]:
        """All (position, sample) pairs of positions (m, 3) passing tests 1 to 3
        (``planner.recon.visible_pairs.VisiblePairs.find``)."""
        return self._pairs.find(positions)

    # ----------------------------------------------------------------- public API
    @staticmethod
    def _key(pos: FloatArray) -> tuple[int, int, int]:
        """The position (3,) rounded to a millimetre: ``np.round(pos * 1000).astype(int64)``
        (Python's round of the same products: also to nearest, ties to even)."""
        x, y, z = pos.tolist()
        return (round(x * 1000.0), round(y * 1000.0), round(z * 1000.0))

    def precompute(self, candidates: ArrayLike) -> None:
        """Direction-independent visibility of many positions at once ((m, 3) metres ENU).

        Stored compactly (CSR, int32 sample indices); later ``candidates_visible`` calls for these
        positions are table look-ups. Replaces an earlier precomputation.
        """
        cands = _points(candidates, "candidates")
        cand, samp = self._visible_pairs(cands)
        key = cand.astype(np.int64) * max(self.n_samples, 1) + samp  # sort by (cand, samp)
        del cand, samp
        key.sort()
        counts = np.bincount(key // max(self.n_samples, 1), minlength=len(cands))
        self._pre_indptr = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
        self._pre_indices = (key % max(self.n_samples, 1)).astype(np.int32)
        n_pairs = key.size
        del key
        self._pre_pos = cands.copy()
        self._pre_keys = {self._key(p): i for i, p in enumerate(cands)}
        log.debug("visibility precomputed for %d positions (%d pairs)", len(cands), n_pairs)

    @property
    def n_precomputed(self) -> int:
        return int(self._pre_pos.shape[0])

    def precomputed_counts(self) -> IntArray:
        """(m,) number of direction-independent visible samples per precomputed position."""
        return np.diff(self._pre_indptr)

    def candidates_visible(self, pos: ArrayLike) -> IntArray:
        """Sample indices (ascending) passing distance, incidence and occlusion tests from pos."""
        return self.view_set(pos).indices

    def _compute_indices(self, p: FloatArray) -> IntArray:
        key = self._key(p)
        i = self._pre_keys.get(key)
        if i is not None:
            a, b = self._pre_indptr[i], self._pre_indptr[i + 1]
            return self._pre_indices[a:b].astype(np.int64)
        hit = self._exact.get(p.tobytes())
        if hit is not None:
            return hit.astype(np.int64)
        pos1 = p[None, :]
        return self._remember(p, np.sort(self._visible_pairs(pos1)[1]).astype(np.int64))

    def _remember(self, p: FloatArray, idx: IntArray) -> IntArray:
        """Keep the ray-cast set ``idx`` (ascending) of position p (3,) as int32 under p's
        exact bytes, so a position the LRU has evicted is not ray-cast again (the same
        position gives the same set: the result is identical, only its cost goes). Bounded by
        ``store_max_indices`` in total (about 4 bytes each); beyond it sets are not kept.
        Returns idx."""
        if self._exact_indices + idx.size <= self.store_max_indices:
            self._exact[p.tobytes()] = idx.astype(np.int32)
            self._exact_indices += int(idx.size)
        return idx

    def view_set(self, pos: ArrayLike) -> VisibleSet:
        """The cached direction-independent ``VisibleSet`` of a position (3,) metres ENU."""
        p = _position(pos)
        key = self._key(p)
        with self._lock:
            hit = self._lru.get(key)
            if hit is not None:
                self._lru.move_to_end(key)
                return hit
            return self._store(p, key, self._compute_indices(p))

    def prefetch(self, positions: ArrayLike) -> int:
        """Cache the ``view_set`` of many positions ((m, 3) metres ENU) at once: those neither
        cached nor precomputed are ray-cast in one batch (``_visible_pairs``), the same sets as
        one ``view_set`` call each (tested), for a fraction of the per-call overhead. Returns
        how many were computed. At most ``cache_size`` positions are kept."""
        with self._lock:
            return self._prefetch(positions)

    def _prefetch(self, positions: ArrayLike) -> int:
        pts = np.asarray(positions, dtype=np.float64).reshape(-1, 3)
        keys = np.round(pts * 1000.0).astype(np.int64).tolist()  # as ``_key``, at once
        todo: dict[tuple[int, int, int], int] = {}
        for i, k in enumerate(keys):
            key = (k[0], k[1], k[2])
            if key not in self._lru and key not in self._pre_keys and key not in todo:
                todo[key] = i
        if not todo:
            return 0
        # ray-cast only those not remembered from before (evicted since): the same sets
        known = {i: self._exact.get(pts[i].tobytes()) for i in todo.values()}
        rows = np.fromiter((i for i, h in known.items() if h is None), dtype=np.int64)
        cand, samp = self._visible_pairs(pts[rows])
        order = np.lexsort((samp, cand))  # by position, then sample (ascending as view_set)
        by_pos, sample = cand[order], samp[order].astype(np.int64)
        cuts = np.searchsorted(by_pos, np.arange(len(rows) + 1))
        j = 0
        for key, i in todo.items():  # stored in the order of the positions, as always
            p = pts[i].copy()
            hit = known[i]
            if hit is None:
                idx = self._remember(p, sample[cuts[j]:cuts[j + 1]])
                j += 1
            else:
                idx = hit.astype(np.int64)
            self._store(p, key, idx)
        return len(rows)

    def _store(self, p: FloatArray, key: tuple[int, int, int], idx: IntArray) -> VisibleSet:
        """Build the ``VisibleSet`` of position p (3,) from its sample indices and cache it."""
        # compiled: the same bits as its numpy twin (planner.recon.compiled_geometry)
        from planner.recon.compiled_geometry import set_geometry  # numba: on first use

        off, dist, cos_inc = set_geometry(self.points, self.normals, idx, p)
        vs = VisibleSet(pos_enu=p.copy(), indices=idx, offsets=off, dist_m=dist,
                        cos_incidence=cos_inc)
        self._lru[key] = vs
        if len(self._lru) > self.cache_size:
            self._lru.popitem(last=False)
        return vs

    def visible(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float) -> IntArray:
        """Sample indices visible from pos looking at (yaw, pitch): adds the FOV test."""
        vs = self.view_set(pos)
        if vs.size == 0:
            return vs.indices
        fwd_ok = self.camera.in_fov(vs.pos_enu, yaw_rad, pitch_rad, self.points[vs.indices])
        return vs.indices[fwd_ok]

    def reference_visible(
        self, pos: ArrayLike, yaw_rad: float | None = None, pitch_rad: float | None = None
    ) -> IntArray:
        """Obviously correct, slow delta(s, v) (``planner.recon.visibility_reference``).

        With yaw and pitch None, only the direction-independent tests (as candidates_visible).
        """
        tris = np.asarray(self.mesh.triangles, dtype=np.float64)
        return reference_visible(self.points, self.normals, self.targets, tris, self.camera,
                                 _position(pos), yaw_rad, pitch_rad, cos_min=self.cos_min,
                                 d_max_m=self.d_max_m)
