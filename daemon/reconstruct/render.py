"""Photos of a capture plan: ray casting the scene mesh with embree, solid-noise albedo, Lambert.

Choice: the project's own ray engine (embree through ``embreex``, as ``planner.recon.visibility``)
and
not an OpenGL renderer: it needs no display or GPU, occlusion is exact (the first hit of the
pixel's ray; no depth-buffer precision), and it is deterministic. One ray through each pixel
centre; the hit point is ``origin + t dir`` with ``t`` from embree (float32, so the mesh is
shifted to its bounding-box minimum first, and ``t`` is recomputed in float64 from the hit face's
plane). The albedo is ``texture.NoiseTexture`` at the hit point, band-limited to the pixel
footprint there; shading is Lambert with flat face normals: ``albedo (ambient + (1 - ambient)
max(0, n . sun))``, the normal turned towards the camera. Pixels with no hit show a uniform sky.

Array contracts: ``Rendered.image`` (H, W) uint8 grey; ``depth_m`` (H, W) float32 distance
along the optical axis (z of the camera frame), NaN where the ray hits nothing; ``face`` (H, W)
int32 hit face, -1 for none.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.params import RenderParams
from daemon.reconstruct.texture import NoiseTexture
from daemon.reconstruct.views import Intrinsics, View
from planner.arrays import FloatArray
from planner.frames import enu_direction_from_yaw_pitch

try:  # pragma: no cover - environment dependent
    from embreex import rtcore_scene as _rtcore_scene
    from embreex.mesh_construction import TriangleMesh as _EmbreeTriangleMesh

    HAVE_EMBREE = True
except ImportError:  # pragma: no cover
    HAVE_EMBREE = False


@dataclass(frozen=True)
class Rendered:
    """One photo (see the module docstring for the arrays)."""

    view: View
    image: np.ndarray
    depth_m: np.ndarray
    face: np.ndarray


def pixel_rays(view: View, intr: Intrinsics) -> FloatArray:
    """(H*W, 3) unit ray directions (world ENU) through the pixel centres, row-major."""
    u = np.arange(intr.width_px, dtype=np.float64) + 0.5
    v = np.arange(intr.height_px, dtype=np.float64) + 0.5
    uu, vv = np.meshgrid(u, v)
    d_cam = np.stack([(uu - intr.cx) / intr.focal_px, (vv - intr.cy) / intr.focal_px,
                      np.ones_like(uu)], axis=-1).reshape(-1, 3)
    d_world = d_cam @ view.rotation_cam_from_world()  # R^T d for each row
    return np.asarray(d_world / np.linalg.norm(d_world, axis=1, keepdims=True))


class Renderer:
    """Renders views of one mesh (metres ENU, outward normals)."""

    def __init__(self, mesh: trimesh.Trimesh, params: RenderParams | None = None) -> None:
        if len(mesh.faces) == 0:
            raise ReconstructError("the scene mesh has no faces", "render")
        self.params = params if params is not None else RenderParams()
        self.mesh = mesh
        self.texture = NoiseTexture(base_wavelength_m=self.params.texture_wavelength_m,
                                    n_octaves=self.params.texture_octaves,
                                    seed=self.params.texture_seed)
        self._verts = np.asarray(mesh.vertices, dtype=np.float64)
        self._faces = np.asarray(mesh.faces, dtype=np.int64)
        self._normals = np.asarray(mesh.face_normals, dtype=np.float64)
        self.shift = self._verts.min(axis=0)
        self.sun = enu_direction_from_yaw_pitch(math.radians(self.params.sun_azimuth_deg),
                                                math.radians(self.params.sun_elevation_deg))
        if HAVE_EMBREE:
            self._scene = _rtcore_scene.EmbreeScene()
            _EmbreeTriangleMesh(scene=self._scene,
                                vertices=(self._verts - self.shift).astype(np.float32),
                                indices=self._faces.astype(np.int32))
        else:  # pragma: no cover - embreex is a dependency on x86_64
            self._intersector = trimesh.ray.ray_triangle.RayMeshIntersector(mesh)

    def first_hits(self, origins: FloatArray, dirs: FloatArray) -> tuple[np.ndarray, FloatArray]:
        """First face hit by each ray ((n,) int, -1 none) and the distance along it ((n,) m,
        NaN none), exact in float64 on the hit face's plane. origins, dirs (n, 3)."""
        if HAVE_EMBREE:
            face = np.asarray(self._scene.run((origins - self.shift).astype(np.float32),
                                              dirs.astype(np.float32)), dtype=np.int64)
        else:  # pragma: no cover
            face = np.full(len(origins), -1, dtype=np.int64)
            tri, ray = self._intersector.intersects_id(origins, dirs, multiple_hits=False)
            face[ray] = tri
        t = np.full(len(origins), np.nan)
        hit = face >= 0
        n = self._normals[face[hit]]
        v0 = self._verts[self._faces[face[hit], 0]]
        denom = np.einsum("ij,ij->i", n, dirs[hit])
        with np.errstate(divide="ignore", invalid="ignore"):
            t[hit] = np.einsum("ij,ij->i", n, v0 - origins[hit]) / denom
        bad = hit & ~(np.isfinite(t) & (t > 0))
        face[bad] = -1
        t[bad] = np.nan
        return face, t

    def depth(self, view: View, intr: Intrinsics) -> np.ndarray:
        """The depth map alone ((H, W) float32, as ``Rendered.depth_m``; no shading)."""
        dirs = pixel_rays(view, intr)
        origins = np.ascontiguousarray(np.broadcast_to(view.pos_enu, dirs.shape))
        _, t = self.first_hits(origins, dirs)
        z = (t * (dirs @ view.rotation_cam_from_world()[2])).astype(np.float32)
        return z.reshape(intr.height_px, intr.width_px)

    def render(self, view: View, intr: Intrinsics) -> Rendered:
        dirs = pixel_rays(view, intr)
        origins = np.broadcast_to(view.pos_enu, dirs.shape)
        face, t = self.first_hits(np.ascontiguousarray(origins), dirs)
        hit = face >= 0
        grey = np.full(dirs.shape[0], float(self.params.sky_grey) / 255.0)
        pts = view.pos_enu + dirs[hit] * t[hit, None]
        fwd = view.rotation_cam_from_world()[2]
        z = t[hit] * (dirs[hit] @ fwd)
        # pixel footprint across the ray (m / px), stretched by the slant of the surface
        n = self._normals[face[hit]]
        cos_inc = np.abs(np.einsum("ij,ij->i", n, dirs[hit]))
        footprint = t[hit] / intr.focal_px / np.maximum(cos_inc, 0.2)
        albedo = self.texture.albedo(pts, footprint)
        n_cam = np.where((np.einsum("ij,ij->i", n, dirs[hit]) > 0)[:, None], -n, n)
        lam = np.clip(n_cam @ self.sun, 0.0, 1.0)
        amb = self.params.ambient
        grey[hit] = albedo * (amb + (1.0 - amb) * lam)
        shape = (intr.height_px, intr.width_px)
        depth = np.full(dirs.shape[0], np.nan, dtype=np.float32)
        depth[hit] = z
        image = np.clip(np.round(grey * 255.0), 0, 255).astype(np.uint8).reshape(shape)
        return Rendered(view, image, depth.reshape(shape), face.astype(np.int32).reshape(shape))
