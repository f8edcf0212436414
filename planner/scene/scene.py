"""The scene the planner works on: a proxy mesh in plan ENU with its geodetic origin.

Frame: metres, plan ENU (x east, y north, z up) from ``origin``; local coordinates (large file
coordinates are recentred by ``planner.scene.mesh_io``, the subtracted offset is ``offset_enu_m``).
The mesh includes the ground (a plane at ``ground_z_m`` for the built-in scenes, which have
``ground_z_m == 0``).

Ground faces: a face belongs to the ground when it is nearly horizontal (``|n_z| >=
cos(ground_max_tilt_deg)``) and all its vertices lie within ``ground_tolerance_m`` of the ground
height (``SceneLimits``). Built-in scenes set the mask exactly; other scenes use that rule.
"""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import trimesh

from planner.arrays import BoolArray, FloatArray
from planner.params import GeoOrigin, PlannerParams, RlmParams, SceneLimits


def mesh_sha256(mesh: trimesh.Trimesh) -> str:
    """SHA-256 of the mesh exported as binary PLY (deterministic for identical meshes)."""
    data = mesh.export(file_type="ply")
    if isinstance(data, str):  # pragma: no cover - binary PLY export returns bytes
        data = data.encode()
    if not isinstance(data, bytes):  # pragma: no cover
        raise TypeError("PLY export did not return bytes")
    return hashlib.sha256(data).hexdigest()


def ground_face_mask(mesh: trimesh.Trimesh, ground_z_m: float,
                     limits: SceneLimits | None = None) -> BoolArray:
    """(F,) bool: faces that are ground by the rule in the module docstring."""
    lim = limits or SceneLimits()
    if len(mesh.faces) == 0:
        return np.zeros(0, dtype=bool)
    nz = np.abs(mesh.face_normals[:, 2])
    flat = nz >= math.cos(math.radians(lim.ground_max_tilt_deg))
    z = mesh.triangles[:, :, 2]
    low = np.all(np.abs(z - ground_z_m) <= lim.ground_tolerance_m, axis=1)
    return np.asarray(flat & low, dtype=bool)


@dataclass(eq=False)
class Scene:
    """A proxy mesh ready for planning.

    name: scene name (built-in name or the file stem); mesh: metres, plan ENU, z up, ground
    included; ground_z_m: ground height in these coordinates; origin: geodetic position of
    (0, 0, 0); offset_enu_m: (3,) what was subtracted from the file's coordinates (zeros if none);
    source: the file path, None for built-in scenes; sha256: of the file, or of the built-in
    mesh's binary-PLY export (computed when empty); default_launch_enu_m: (k, 3) or None;
    ground_mask: (F,) bool ground faces (computed by the rule in the module docstring when None);
    warnings: what loading reported (ground not at 0, recentring, repairs);
    load_origin, load_ground_z_m: the ``origin`` and ``ground_z_m`` arguments ``load_scene`` was
    given (None for built-in scenes): ``load_scene(source, load_origin, load_ground_z_m, limits)``
    rebuilds exactly this scene (``origin`` may differ from ``load_origin``: it moves with a
    ground shift).
    """

    name: str
    mesh: trimesh.Trimesh
    ground_z_m: float
    origin: GeoOrigin = field(default_factory=GeoOrigin)
    offset_enu_m: FloatArray = field(default_factory=lambda: np.zeros(3))
    source: str | None = None
    sha256: str = ""
    default_launch_enu_m: FloatArray | None = None
    ground_mask: BoolArray | None = None
    warnings: tuple[str, ...] = ()
    load_origin: GeoOrigin | None = None
    load_ground_z_m: float | None = None

    def __post_init__(self) -> None:
        self.offset_enu_m = np.asarray(self.offset_enu_m, dtype=np.float64).reshape(3)
        if self.default_launch_enu_m is not None:
            pts = np.asarray(self.default_launch_enu_m, dtype=np.float64)
            if pts.ndim != 2 or pts.shape[1] != 3:
                raise ValueError(f"default_launch_enu_m: expected (k, 3), got {pts.shape}")
            self.default_launch_enu_m = pts
        if self.ground_mask is None:
            self.ground_mask = ground_face_mask(self.mesh, self.ground_z_m)
        else:
            mask = np.asarray(self.ground_mask, dtype=bool)
            if mask.shape != (len(self.mesh.faces),):
                raise ValueError(f"ground_mask: expected ({len(self.mesh.faces)},), "
                                 f"got {mask.shape}")
            self.ground_mask = mask
        if not self.sha256:
            self.sha256 = mesh_sha256(self.mesh)

    @property
    def ground_faces(self) -> BoolArray:
        """(F,) bool ground faces (never None after construction)."""
        assert self.ground_mask is not None
        return self.ground_mask

    @property
    def bounds_m(self) -> FloatArray:
        """(2, 3) min and max corner of the mesh, metres ENU."""
        return np.asarray(self.mesh.bounds, dtype=np.float64)

    @property
    def footprint_area_m2(self) -> float:
        """Area of the mesh's horizontal bounding rectangle (ground included)."""
        b = self.bounds_m
        return float((b[1, 0] - b[0, 0]) * (b[1, 1] - b[0, 1]))

    def is_large(self, params: PlannerParams | RlmParams) -> bool:
        """Large scene (paper: 12 tasks, d_ext 10 m, r_neib 7 m) when the footprint exceeds
        ``RlmParams.large_scene_area_m2``."""
        rlm = params.rlm if isinstance(params, PlannerParams) else params
        return self.footprint_area_m2 > rlm.large_scene_area_m2

    @cached_property
    def buildings_mesh(self) -> trimesh.Trimesh:
        """The mesh without its ground faces (may be empty)."""
        keep = ~self.ground_faces
        return trimesh.Trimesh(self.mesh.vertices.copy(), self.mesh.faces[keep].copy(),
                               process=False)

    @property
    def top_z_m(self) -> float:
        """Highest point of the mesh (metres ENU)."""
        return float(self.bounds_m[1, 2])

    def summary(self) -> dict[str, object]:
        """Plain figures for reports and ``inspect``."""
        b = self.bounds_m
        return {
            "name": self.name,
            "source": self.source,
            "sha256": self.sha256,
            "faces": len(self.mesh.faces),
            "vertices": len(self.mesh.vertices),
            "bounds_m": b.round(3).tolist(),
            "footprint_area_m2": round(self.footprint_area_m2, 1),
            "ground_z_m": self.ground_z_m,
            "offset_enu_m": self.offset_enu_m.tolist(),
            "warnings": list(self.warnings),
            "load_ground_z_m": self.load_ground_z_m,
        }
