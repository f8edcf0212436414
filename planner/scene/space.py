"""Safe space: a fast clearance query for arbitrary points, its exact reference, and "inside".

Clearance is the distance to the nearest surface, the mesh or the ground plane (the ground
continues beyond the mesh's edges), negative inside solid (a building, or below the ground).

Clearance field (built once per scene):

- a regular grid of nodes ``h`` apart (``SamplingParams.clearance_voxel_m``, coarsened when the
  grid would exceed ``field_max_voxels``) over the flight volume (``flight_volume_m``) plus
  ``field_pad_m``, starting two nodes below the ground, with a node layer on the ground;
- marking: points are laid on every face on a barycentric lattice ``s`` apart
  (``s = field_point_spacing_factor * h``); the node nearest each point is marked, and so is
  the whole node layer on the ground;
- ``d`` = exact Euclidean distance transform (scipy's bits; compiled when the voxel is a power
  of two: planner.scene.compiled_field) from every node to the nearest marked node;
- sign: nodes below the ground, and free nodes enclosed by marked nodes and the ground (flood fill
  from the grid border: building interiors), are negative;
- query: trilinear interpolation of the node values (``clearance_m``).

A building whose shell has a hole wider than a voxel is not filled by the flood fill, so its
interior gets positive values; ``inside`` (rays, below) still classifies it, and candidate
selection uses both tests.

Error bound (``error_bound_m = h * sqrt(3) + s``): every surface point is within ``s`` of a
lattice point, whose node is within ``h*sqrt(3)/2``; every marked node is within ``h*sqrt(3)/2``
of the surface; so node values are within ``h*sqrt(3)/2 + s`` of the true distance. Trilinear
interpolation of a 1-Lipschitz function adds at most ``h*sqrt(3)/2`` (the weighted distance to the
cell corners, largest at the cell centre). Hence, inside the grid and away from sign changes,
``|clearance_m(p) - exact_clearance_m(p)| <= error_bound_m``; a caller that needs a true
clearance of ``d`` requires ``clearance_m(p) >= d + error_bound_m``. Outside the grid the fast value
is a lower bound: the distance to the mesh's bounding box or to the ground, whichever is nearer
(below the ground: ``z - ground``).

Inside (``inside``, also the sign of ``exact_clearance_m``): a point below the ground is inside;
otherwise ``inside_rays`` rays are cast (straight up, and tilted 30 degrees from vertical at evenly
spread headings). Along each ray the crossings are summed: +1 where the ray leaves through a face
(direction . outward normal > 0), -1 where it enters; a positive sum means the ray started inside
(this generalised winding number is right for overlapping closed bodies, and for buildings without
bottom faces, since upward rays never need them). The point is inside when a majority of rays say
so, which tolerates holes and a few misoriented faces in user meshes. It relies on outward face
normals, which ``planner.scene.mesh_io`` establishes on load. Upward rays never hit the ground, so
the
ground plane needs no orientation for points above it.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator

import numpy as np
import trimesh
from numpy.typing import ArrayLike
from scipy import ndimage

from planner.arrays import BoolArray, Float32Array, FloatArray
from planner.params import PlannerParams
from planner.scene.scene import Scene

log = logging.getLogger(__name__)


TILT_RAD = math.radians(30.0)  # tilt of the non-vertical inside rays
_INSIDE_CHUNK = 100_000  # points per ray-casting batch (bounds memory)
GROUND_LIFT_M = 1e-3  # rays of points at ground level start this far above the ground


def _points(points: ArrayLike, name: str = "points") -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected (..., 3) array, got shape {arr.shape}")
    return arr


def inside_directions(n_rays: int) -> FloatArray:
    """(n_rays, 3) unit ray directions: up, then tilted TILT_RAD at headings 45 + k*360/(n-1)."""
    dirs = [np.array([0.0, 0.0, 1.0])]
    m = n_rays - 1
    for k in range(m):
        az = math.radians(45.0) + 2 * math.pi * k / m
        dirs.append(np.array([math.sin(TILT_RAD) * math.cos(az),
                              math.sin(TILT_RAD) * math.sin(az), math.cos(TILT_RAD)]))
    return np.asarray(dirs)


def solid_inside(mesh: trimesh.Trimesh, points: ArrayLike, ground_z_m: float,
                 n_rays: int = 5) -> BoolArray:
    """(...,) bool: inside solid by the rule in the module docstring. points: (..., 3) ENU m."""
    p = _points(points)
    flat = p.reshape(-1, 3)
    out = flat[:, 2] < ground_z_m - 1e-9
    todo_all = np.flatnonzero(~out)
    if len(mesh.faces) == 0:
        return out.reshape(p.shape[:-1])
    dirs = inside_directions(n_rays)
    normals = mesh.face_normals
    for start in range(0, len(todo_all), _INSIDE_CHUNK):
        todo = todo_all[start:start + _INSIDE_CHUNK]
        start_pts = flat[todo].copy()
        # a point on the ground starts its rays just above it (not on coplanar bottom faces)
        start_pts[:, 2] = np.maximum(start_pts[:, 2], ground_z_m + GROUND_LIFT_M)
        origins = np.repeat(start_pts, len(dirs), axis=0)
        rdirs = np.tile(dirs, (len(todo), 1))
        tri, ray = mesh.ray.intersects_id(origins, rdirs, multiple_hits=True, max_hits=64)
        sign = np.sign(np.einsum("ij,ij->i", rdirs[ray], normals[tri]))
        wind = np.bincount(ray, weights=sign, minlength=len(origins))
        votes = (wind > 0.5).reshape(len(todo), len(dirs)).sum(axis=1)
        out[todo] = 2 * votes > len(dirs)
    return out.reshape(p.shape[:-1])


def flight_volume_m(scene: Scene, params: PlannerParams) -> FloatArray:
    """(2, 3) box of the candidate flight volume: footprint + footprint_margin_m, from
    ground + min_alt_m to the highest point + max_alt_above_top_m."""
    sp = params.sampling
    b = scene.bounds_m
    top = max(float(b[1, 2]), scene.ground_z_m)
    lo = np.array([b[0, 0] - sp.footprint_margin_m, b[0, 1] - sp.footprint_margin_m,
                   scene.ground_z_m + sp.min_alt_m])
    hi = np.array([b[1, 0] + sp.footprint_margin_m, b[1, 1] + sp.footprint_margin_m,
                   max(top + sp.max_alt_above_top_m, lo[2])])
    return np.stack([lo, hi])


def surface_lattice(mesh: trimesh.Trimesh, spacing_m: float,
                    chunk: int = 2_000_000) -> Iterator[FloatArray]:
    """Yield (m, 3) points on every face, a barycentric lattice with edge steps <= spacing_m
    (every surface point is within spacing_m of one), in chunks of about ``chunk`` points."""
    tri = np.asarray(mesh.triangles, dtype=np.float64)
    edges = np.linalg.norm(tri - np.roll(tri, 1, axis=1), axis=2).max(axis=1)
    ks = np.maximum(1, np.ceil(edges / spacing_m)).astype(np.int64)
    for k in np.unique(ks):
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        keep = (i + j) <= k
        w = np.column_stack([i[keep], j[keep], k - i[keep] - j[keep]]).astype(np.float64) / k
        sel = np.flatnonzero(ks == k)
        per = max(1, chunk // len(w))
        for start in range(0, len(sel), per):
            t = tri[sel[start:start + per]]
            yield np.einsum("mv,fvc->fmc", w, t).reshape(-1, 3)


class SafeSpace:
    """Clearance field of one scene (see the module docstring). Built once; queries are pure."""

    def __init__(self, scene: Scene, params: PlannerParams) -> None:
        sp = params.sampling
        self.scene = scene
        self.mesh = scene.mesh
        self.ground_z_m = float(scene.ground_z_m)
        self.n_rays = sp.inside_rays
        self.flight_volume_m = flight_volume_m(scene, params)
        h = sp.clearance_voxel_m
        lo = self.flight_volume_m[0].copy()
        hi = self.flight_volume_m[1].copy()
        lo[:2] -= sp.field_pad_m
        hi += sp.field_pad_m
        shape = self._shape(lo, hi, h)
        n_vox = int(np.prod(shape))
        if n_vox > sp.field_max_voxels:
            h_new = h
            while int(np.prod(shape)) > sp.field_max_voxels:
                h_new *= max(1.01, (int(np.prod(shape)) / sp.field_max_voxels) ** (1.0 / 3.0))
                shape = self._shape(lo, hi, h_new)
            log.warning("clearance field: %d voxels at %.2f m exceed field_max_voxels = %d; "
                        "using %.2f m voxels", n_vox, h, sp.field_max_voxels, h_new)
            h = h_new
        self.voxel_m = h
        self.origin_m = np.array([lo[0], lo[1], self.ground_z_m - 2 * h])
        self.shape = shape
        spacing = sp.field_point_spacing_factor * h
        self.error_bound_m = h * math.sqrt(3.0) + spacing
        self.field = self._build(spacing)
        self.grid_bounds_m = np.stack([self.origin_m,
                                       self.origin_m + (np.array(shape) - 1) * h])
        self._mesh_box = np.asarray(self.mesh.bounds, dtype=np.float64)
        # the in-grid look-up compiled (planner.scene.compiled_clearance: the same bits); False:
        # scipy's map_coordinates, its reference twin
        self.compiled = True

    def _shape(self, lo: FloatArray, hi: FloatArray, h: float) -> tuple[int, int, int]:
        z0 = self.ground_z_m - 2 * h
        ext = np.array([hi[0] - lo[0], hi[1] - lo[1], hi[2] - z0])
        n = np.ceil(ext / h).astype(int) + 1
        return int(n[0]), int(n[1]), int(n[2])

    def _build(self, spacing: float) -> Float32Array:
        h, o, shape = self.voxel_m, self.origin_m, self.shape
        from planner.scene.compiled_field import mark_nodes, signed_field

        marked = np.zeros(shape, dtype=bool)
        for pts in surface_lattice(self.mesh, spacing):
            mark_nodes(marked, pts, o, h)
        marked[:, :, 2] = True  # the ground plane, everywhere
        slab = np.zeros(shape, dtype=bool)
        slab[:, :, :2] = True  # node layers below the ground (layer 2 is on the ground)
        free = ~(marked | slab)
        labels, _ = ndimage.label(free)
        border = np.unique(np.concatenate([
            labels[0].ravel(), labels[-1].ravel(), labels[:, 0].ravel(), labels[:, -1].ravel(),
            labels[:, :, -1].ravel()]))
        interior = slab | (free & ~np.isin(labels, border))
        del labels, free
        field = signed_field(marked, interior, h)  # scipy's exact transform, or its bits
        log.debug("clearance field %s at %.2f m: %d marked, %d interior nodes", shape, h,
                  int(marked.sum()), int(interior.sum()))
        return field

    # ------------------------------------------------------------------ queries

    def clearance_m(self, points: ArrayLike) -> FloatArray:
        """(...,) fast signed clearance in metres (negative or 0 inside solid).
        points: (..., 3) metres ENU. Within ``error_bound_m`` of the exact value in the grid.
        Points all inside the grid are looked up by the compiled kernel
        (planner.scene.compiled_clearance, imported at the first call: numba), the same bits as
        ``reference_clearance_m``, which takes the rest."""
        p = _points(points)
        if self.compiled:
            from planner.scene.compiled_clearance import trilinear_clearance

            out = trilinear_clearance(self.field, p.reshape(-1, 3), self.origin_m,
                                      self.voxel_m)
            if out is not None:
                return out.reshape(p.shape[:-1])
        return self.reference_clearance_m(p)

    def reference_clearance_m(self, points: ArrayLike) -> FloatArray:
        """``clearance_m`` by scipy's ``map_coordinates`` (the compiled look-up's twin)."""
        p = _points(points)
        flat = p.reshape(-1, 3)
        g = (flat - self.origin_m) / self.voxel_m
        hi = np.array(self.shape) - 1
        in_grid = np.all((g >= 0) & (g <= hi), axis=1)
        if in_grid.all():  # the usual case: the same values, without the masked copies
            inner = ndimage.map_coordinates(self.field, g.T, order=1, mode="nearest",
                                            prefilter=False)
            return np.asarray(inner, dtype=np.float64).reshape(p.shape[:-1])
        out = np.empty(len(flat))
        if in_grid.any():
            out[in_grid] = ndimage.map_coordinates(self.field, g[in_grid].T, order=1,
                                                   mode="nearest", prefilter=False)
        if not in_grid.all():
            q = flat[~in_grid]
            gap = np.maximum(self._mesh_box[0] - q, 0.0) + np.maximum(q - self._mesh_box[1], 0.0)
            lower = np.linalg.norm(gap, axis=1)
            above = q[:, 2] - self.ground_z_m
            out[~in_grid] = np.where(above < 0, above, np.minimum(lower, above))
        return out.reshape(p.shape[:-1])

    def inside(self, points: ArrayLike) -> BoolArray:
        """(...,) bool: inside solid (a building, or below the ground). points: (..., 3)."""
        return solid_inside(self.mesh, points, self.ground_z_m, self.n_rays)

    def exact_clearance_m(self, points: ArrayLike) -> FloatArray:
        """(...,) reference: exact distance to the mesh (trimesh.proximity) or to the ground
        plane, whichever is nearer; negative inside solid."""
        p = _points(points)
        flat = p.reshape(-1, 3)
        _, dist, _ = trimesh.proximity.closest_point(self.mesh, flat)
        dist = np.minimum(np.asarray(dist, dtype=np.float64),
                          np.abs(flat[:, 2] - self.ground_z_m))
        signed = np.where(self.inside(flat), -dist, dist)
        return signed.reshape(p.shape[:-1])

    def is_safe(self, points: ArrayLike, d_clear_m: float) -> BoolArray:
        """(...,) bool: guaranteed true clearance >= d_clear_m (fast value minus the bound)."""
        return self.clearance_m(points) >= d_clear_m + self.error_bound_m
