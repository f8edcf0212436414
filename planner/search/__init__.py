"""The hybrid-A* search that grows each vehicle's quintic trajectory.

Modules: hybrid_astar, contributions (the cache of the candidates' c), kernels.
"""

# The public face of planner.search: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.search.boxes import reference_segment_boxes, segment_boxes
    from planner.search.contributions import ContributionCache
    from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M, PathSearch
    from planner.search.kernels import (
        Keepout,
        SafetyChecker,
        Timeline,
        cruise_velocity,
        evaluate,
        fit_segments,
        geometric_energy,
        hover_safe,
        jerk_energy,
        min_distance_to_others,
        nominal_time,
        quintic_coeffs,
        reference_within_limits,
        stop_segments,
        within_limits,
    )
    from planner.search.search_types import (
        ClearanceFn,
        ContributionSource,
        SearchResult,
        StartState,
        Step,
    )

__all__ = [
    "TARGET_CLEARANCE_MARGIN_M",
    "ClearanceFn",
    "ContributionCache",
    "ContributionSource",
    "Keepout",
    "PathSearch",
    "SafetyChecker",
    "SearchResult",
    "StartState",
    "Step",
    "Timeline",
    "cruise_velocity",
    "evaluate",
    "fit_segments",
    "geometric_energy",
    "hover_safe",
    "jerk_energy",
    "min_distance_to_others",
    "nominal_time",
    "quintic_coeffs",
    "reference_segment_boxes",
    "reference_within_limits",
    "segment_boxes",
    "stop_segments",
    "within_limits",
]

_LAZY = {
    "TARGET_CLEARANCE_MARGIN_M": "planner.search.hybrid_astar",
    "ClearanceFn": "planner.search.search_types",
    "ContributionCache": "planner.search.contributions",
    "ContributionSource": "planner.search.search_types",
    "Keepout": "planner.search.kernels",
    "PathSearch": "planner.search.hybrid_astar",
    "SafetyChecker": "planner.search.kernels",
    "SearchResult": "planner.search.search_types",
    "StartState": "planner.search.search_types",
    "Step": "planner.search.search_types",
    "Timeline": "planner.search.kernels",
    "cruise_velocity": "planner.search.kernels",
    "evaluate": "planner.search.kernels",
    "fit_segments": "planner.search.kernels",
    "geometric_energy": "planner.search.kernels",
    "hover_safe": "planner.search.kernels",
    "jerk_energy": "planner.search.kernels",
    "min_distance_to_others": "planner.search.kernels",
    "nominal_time": "planner.search.kernels",
    "quintic_coeffs": "planner.search.kernels",
    "reference_segment_boxes": "planner.search.boxes",
    "reference_within_limits": "planner.search.kernels",
    "segment_boxes": "planner.search.boxes",
    "stop_segments": "planner.search.kernels",
    "within_limits": "planner.search.kernels",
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
