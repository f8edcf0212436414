"""Segment-blocked tests against one mesh for planner.recon.visibility (delta's occlusion test):
embree (``embreex``, the engine trimesh uses when it is installed) when available, else
trimesh's much slower ray engine. Embree is float32, so the mesh is shifted to its own
bounding-box minimum first.
"""

from __future__ import annotations

import logging

import numpy as np
import trimesh

from planner.arrays import BoolArray, FloatArray, IntArray, row_norms

log = logging.getLogger(__name__)


try:  # pragma: no cover - the import itself is environment dependent
    from embreex import rtcore_scene as _rtcore_scene
    from embreex.mesh_construction import TriangleMesh as _EmbreeTriangleMesh

    HAVE_EMBREE = True
except ImportError:  # pragma: no cover
    HAVE_EMBREE = False


class Occlusion:
    """Segment-blocked test against one mesh: embree when available, else trimesh's engine."""

    def __init__(self, mesh: trimesh.Trimesh) -> None:
        self.mesh = mesh
        verts = np.asarray(mesh.vertices, dtype=np.float64)
        self.shift = verts.min(axis=0) if len(verts) else np.zeros(3)
        self.backend = "embree" if HAVE_EMBREE else "trimesh"
        if HAVE_EMBREE:
            self._scene = _rtcore_scene.EmbreeScene()
            _EmbreeTriangleMesh(
                scene=self._scene,
                vertices=(verts - self.shift).astype(np.float32),
                indices=np.asarray(mesh.faces, dtype=np.int32),
            )
        else:  # pragma: no cover - embreex is a dependency on x86_64
            log.warning("embreex is not installed: visibility uses trimesh's slow ray engine")

    def blocked(self, origins: FloatArray, targets: FloatArray) -> BoolArray:
        """(n,) bool: is the open segment origins[i] -> targets[i] hit by a triangle?"""
        vec = targets - origins
        length = row_norms(vec)  # np.linalg.norm(vec, axis=1), bit for bit
        dirs = vec / np.maximum(length, 1e-12)[:, None]
        if self.backend == "embree":
            out = self._scene.run(
                (origins - self.shift).astype(np.float32),
                dirs.astype(np.float32),
                dists=length.astype(np.float32),
                query="OCCLUDED",
            )
            return np.asarray(out) != -1
        _tri, ray, loc = self.mesh.ray.intersects_id(  # pragma: no cover
            origins, dirs, multiple_hits=False, return_locations=True
        )
        res = np.zeros(len(origins), dtype=bool)  # pragma: no cover
        hit_d = np.linalg.norm(loc - origins[ray], axis=1)  # pragma: no cover
        res[ray[hit_d < length[ray]]] = True  # pragma: no cover
        return res  # pragma: no cover

    def blocked_pairs(self, positions: FloatArray, cand: IntArray, targets: FloatArray,
                      samp: IntArray) -> BoolArray:
        """(T,) bool: ``blocked(positions[cand], targets[samp])``, the same rays, with embree
        formed in one compiled loop (planner.recon.compiled_range.ray_inputs: the same bits)."""
        if self.backend != "embree":  # pragma: no cover - embreex is a dependency on x86_64
            return self.blocked(np.take(positions, cand, axis=0), np.take(targets, samp, axis=0))
        from planner.recon.compiled_range import ray_inputs  # numba: imported on first use

        org32, dir32, len32 = ray_inputs(positions, cand, targets, samp, self.shift)
        out = self._scene.run(org32, dir32, dists=len32, query="OCCLUDED")
        return np.asarray(out) != -1

    def first_hit_m(self, origins: FloatArray, dirs: FloatArray) -> FloatArray:
        """(n,) distance in metres from origins[i] along the unit dirs[i] to the first triangle
        hit; inf where the ray hits nothing (planner.recon.image_range)."""
        if self.backend == "embree":
            out = np.asarray(self._scene.run((origins - self.shift).astype(np.float32),
                                             dirs.astype(np.float32), query="DISTANCE"),
                             dtype=np.float64)
            out[~np.isfinite(out) | (out >= 1e30)] = np.inf
            return out
        res = np.full(len(origins), np.inf)  # pragma: no cover
        _tri, ray, loc = self.mesh.ray.intersects_id(  # pragma: no cover
            origins, dirs, multiple_hits=False, return_locations=True
        )
        res[ray] = np.linalg.norm(loc - origins[ray], axis=1)  # pragma: no cover
        return res  # pragma: no cover


__all__ = ["HAVE_EMBREE", "Occlusion"]
