"""The scene: a proxy mesh loaded robustly (or built in), its surface samples and its safe space.

Modules: builtin, builtin_tall, compiled_clearance (the clearance look-up compiled, the same bits
as scipy's), compiled_field (the clearance field's marking and distance transform compiled, the
same bits as numpy's and scipy's), mesh_header, mesh_io, parts, sampling, scene, space.
"""

# The public face of planner.scene: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.scene.builtin import (
        GROUND_CELL_M,
        MAX_LAUNCH_POINTS,
        SCENE_NAMES,
        build_scene,
        default_launch_points,
        resolve_scene,
    )
    from planner.scene.builtin_tall import statue, tower
    from planner.scene.compiled_clearance import trilinear_clearance
    from planner.scene.compiled_field import (
        exact_power_of_two,
        mark_nodes,
        reference_mark_nodes,
        reference_signed_field,
        signed_field,
    )
    from planner.scene.launch import launch_points
    from planner.scene.mesh_header import header_face_count
    from planner.scene.mesh_io import (
        FORMATS,
        WRITE_FORMATS,
        file_to_enu,
        load_scene,
        write_scene_mesh,
    )
    from planner.scene.parts import ROOF_EMBED_M, oriented, prism, rect
    from planner.scene.sampling import SurfaceSamples, sample_surface
    from planner.scene.scene import Scene, ground_face_mask, mesh_sha256
    from planner.scene.space import (
        GROUND_LIFT_M,
        TILT_RAD,
        SafeSpace,
        flight_volume_m,
        inside_directions,
        solid_inside,
        surface_lattice,
    )

__all__ = [
    "FORMATS",
    "GROUND_CELL_M",
    "GROUND_LIFT_M",
    "MAX_LAUNCH_POINTS",
    "ROOF_EMBED_M",
    "SCENE_NAMES",
    "TILT_RAD",
    "WRITE_FORMATS",
    "SafeSpace",
    "Scene",
    "SurfaceSamples",
    "build_scene",
    "default_launch_points",
    "exact_power_of_two",
    "file_to_enu",
    "flight_volume_m",
    "ground_face_mask",
    "header_face_count",
    "inside_directions",
    "launch_points",
    "load_scene",
    "mark_nodes",
    "mesh_sha256",
    "oriented",
    "prism",
    "rect",
    "reference_mark_nodes",
    "reference_signed_field",
    "resolve_scene",
    "sample_surface",
    "signed_field",
    "solid_inside",
    "statue",
    "surface_lattice",
    "tower",
    "trilinear_clearance",
    "write_scene_mesh",
]

_LAZY = {
    "FORMATS": "planner.scene.mesh_io",
    "GROUND_CELL_M": "planner.scene.builtin",
    "GROUND_LIFT_M": "planner.scene.space",
    "MAX_LAUNCH_POINTS": "planner.scene.builtin",
    "ROOF_EMBED_M": "planner.scene.parts",
    "SCENE_NAMES": "planner.scene.builtin",
    "TILT_RAD": "planner.scene.space",
    "WRITE_FORMATS": "planner.scene.mesh_io",
    "SafeSpace": "planner.scene.space",
    "Scene": "planner.scene.scene",
    "SurfaceSamples": "planner.scene.sampling",
    "build_scene": "planner.scene.builtin",
    "default_launch_points": "planner.scene.builtin",
    "exact_power_of_two": "planner.scene.compiled_field",
    "file_to_enu": "planner.scene.mesh_io",
    "flight_volume_m": "planner.scene.space",
    "ground_face_mask": "planner.scene.scene",
    "header_face_count": "planner.scene.mesh_header",
    "inside_directions": "planner.scene.space",
    "launch_points": "planner.scene.launch",
    "load_scene": "planner.scene.mesh_io",
    "mark_nodes": "planner.scene.compiled_field",
    "mesh_sha256": "planner.scene.scene",
    "oriented": "planner.scene.parts",
    "prism": "planner.scene.parts",
    "rect": "planner.scene.parts",
    "reference_mark_nodes": "planner.scene.compiled_field",
    "reference_signed_field": "planner.scene.compiled_field",
    "resolve_scene": "planner.scene.builtin",
    "sample_surface": "planner.scene.sampling",
    "signed_field": "planner.scene.compiled_field",
    "solid_inside": "planner.scene.space",
    "statue": "planner.scene.builtin_tall",
    "surface_lattice": "planner.scene.space",
    "tower": "planner.scene.builtin_tall",
    "trilinear_clearance": "planner.scene.compiled_clearance",
    "write_scene_mesh": "planner.scene.mesh_io",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
