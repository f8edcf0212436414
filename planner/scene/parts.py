"""Mesh primitives of the built-in scenes (planner.scene.builtin, planner.scene.builtin_tall):
rectangles,
closed prisms with outward normals; every length in metres, z up."""

from __future__ import annotations

import trimesh
from shapely import affinity
from shapely.geometry import Polygon, box

ROOF_EMBED_M = 0.2  # roofs and cones sink this far into the part below (no coplanar faces)


def rect(cx: float, cy: float, w: float, d: float, angle_deg: float = 0.0) -> Polygon:
    poly = box(cx - w / 2, cy - d / 2, cx + w / 2, cy + d / 2)
    return affinity.rotate(poly, angle_deg, origin=(cx, cy)) if angle_deg else poly


def oriented(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Closed part with outward normals (positive volume)."""
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def prism(poly: Polygon, z0: float, z1: float) -> trimesh.Trimesh:
    mesh = trimesh.creation.extrude_polygon(poly, z1 - z0)
    mesh.apply_translation((0.0, 0.0, z0))
    return oriented(mesh)
