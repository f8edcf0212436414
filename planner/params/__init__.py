"""The planner's parameters, tolerances and limits, and those every layer shares, documented.

The models are pydantic (validated, immutable) so that a wrong value in a config file gives an
error that names the field. Defaults follow Sui et al., Drones 2023, section 4.2.3, where the paper
gives a value; where it does not, the choice is written next to the field.

One module per group, this face names them all (``from planner.params import PlannerParams``):
``planner_params`` (``PlannerParams``, one of each below, written into every plan file),
``viewpoints`` (the camera, the surface samples and candidate viewpoints), ``recon`` (the
reconstructability heuristic, the loss map and its tasks), ``search`` (the viewpoint search and
the planning loop), ``mission`` (the task allocation, the re-plan), ``geo`` (the scene's geodetic
origin) and ``limits``: the limits a plan and a flight keep (vehicle kinematics, separation and
clearance, scene size, battery). Fleet-only models (flight execution, the simulated vehicles)
are in fleet.params, named presets in planner.presets.

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_deg`` degrees, ``_mps`` m/s,
``_mps2`` m/s^2, ``_dps`` degrees per second.
"""

# The public face of planner.params: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.params.geo import GeoOrigin
    from planner.params.limits import BatteryParams, SafetyParams, SceneLimits, VehicleLimits
    from planner.params.mission import AllocationParams, ReplanParams
    from planner.params.planner_params import PlannerParams
    from planner.params.recon import ReconParams, RlmParams
    from planner.params.search import SearchParams
    from planner.params.viewpoints import CameraParams, SamplingParams

__all__ = [
    "AllocationParams",
    "BatteryParams",
    "CameraParams",
    "GeoOrigin",
    "PlannerParams",
    "ReconParams",
    "ReplanParams",
    "RlmParams",
    "SafetyParams",
    "SamplingParams",
    "SceneLimits",
    "SearchParams",
    "VehicleLimits",
]

_LAZY = {
    "AllocationParams": "planner.params.mission",
    "BatteryParams": "planner.params.limits",
    "CameraParams": "planner.params.viewpoints",
    "GeoOrigin": "planner.params.geo",
    "PlannerParams": "planner.params.planner_params",
    "ReconParams": "planner.params.recon",
    "ReplanParams": "planner.params.mission",
    "RlmParams": "planner.params.recon",
    "SafetyParams": "planner.params.limits",
    "SamplingParams": "planner.params.viewpoints",
    "SceneLimits": "planner.params.limits",
    "SearchParams": "planner.params.search",
    "VehicleLimits": "planner.params.limits",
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
