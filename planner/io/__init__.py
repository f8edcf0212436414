"""The plan file (the contract with the fleet, the daemon and outside tools), its scene reference
and exports.

Modules: export, planfile, scene_ref, sortie_file.
"""

# The public face of planner.io: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.io.export import (
        MAV_AUTOPILOT_PX4,
        MAV_CMD_DO_CHANGE_SPEED,
        MAV_CMD_DO_MOUNT_CONTROL,
        MAV_CMD_IMAGE_START_CAPTURE,
        MAV_CMD_NAV_LAND,
        MAV_CMD_NAV_TAKEOFF,
        MAV_CMD_NAV_WAYPOINT,
        MAV_FRAME_GLOBAL_RELATIVE_ALT,
        MAV_FRAME_MISSION,
        MAV_TYPE_QUADROTOR,
        export_plan,
        geojson,
        qgc_plan,
    )
    from planner.io.plan_json import os_reason, plan_from_dict, plan_to_json, read_plan, write_plan
    from planner.io.planfile import SCHEMA, Capture, Plan, VehiclePlan, capture_at, plan_params_dict
    from planner.io.scene_ref import (
        PATH_BASE,
        first_existing,
        locate,
        recorded_file_to_enu,
        scene_candidates,
        scene_entry,
    )
    from planner.io.sortie_file import Sortie, sorties_from_dict

__all__ = [
    "MAV_AUTOPILOT_PX4",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_DO_MOUNT_CONTROL",
    "MAV_CMD_IMAGE_START_CAPTURE",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_MISSION",
    "MAV_TYPE_QUADROTOR",
    "PATH_BASE",
    "SCHEMA",
    "Capture",
    "Plan",
    "Sortie",
    "VehiclePlan",
    "capture_at",
    "export_plan",
    "first_existing",
    "geojson",
    "locate",
    "os_reason",
    "plan_from_dict",
    "plan_params_dict",
    "plan_to_json",
    "qgc_plan",
    "read_plan",
    "recorded_file_to_enu",
    "scene_candidates",
    "scene_entry",
    "sorties_from_dict",
    "write_plan",
]

_LAZY = {
    "MAV_AUTOPILOT_PX4": "planner.io.export",
    "MAV_CMD_DO_CHANGE_SPEED": "planner.io.export",
    "MAV_CMD_DO_MOUNT_CONTROL": "planner.io.export",
    "MAV_CMD_IMAGE_START_CAPTURE": "planner.io.export",
    "MAV_CMD_NAV_LAND": "planner.io.export",
    "MAV_CMD_NAV_TAKEOFF": "planner.io.export",
    "MAV_CMD_NAV_WAYPOINT": "planner.io.export",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT": "planner.io.export",
    "MAV_FRAME_MISSION": "planner.io.export",
    "MAV_TYPE_QUADROTOR": "planner.io.export",
    "PATH_BASE": "planner.io.scene_ref",
    "SCHEMA": "planner.io.planfile",
    "Capture": "planner.io.planfile",
    "Plan": "planner.io.planfile",
    "Sortie": "planner.io.sortie_file",
    "VehiclePlan": "planner.io.planfile",
    "capture_at": "planner.io.planfile",
    "export_plan": "planner.io.export",
    "first_existing": "planner.io.scene_ref",
    "geojson": "planner.io.export",
    "locate": "planner.io.scene_ref",
    "os_reason": "planner.io.plan_json",
    "plan_from_dict": "planner.io.plan_json",
    "plan_params_dict": "planner.io.planfile",
    "plan_to_json": "planner.io.plan_json",
    "qgc_plan": "planner.io.export",
    "read_plan": "planner.io.plan_json",
    "recorded_file_to_enu": "planner.io.scene_ref",
    "scene_candidates": "planner.io.scene_ref",
    "scene_entry": "planner.io.scene_ref",
    "sorties_from_dict": "planner.io.sortie_file",
    "write_plan": "planner.io.plan_json",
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
