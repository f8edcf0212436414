"""The hybrid-A* search that grows each vehicle's quintic trajectory.

Modules: hybrid_astar, hops (the hop model), contributions (the cache of the candidates' c),
kernels.
"""

# The public face of planner.search: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.search.boxes import reference_segment_boxes, segment_boxes, speed_bounds
    from planner.search.contributions import ContributionCache
    from planner.search.gain_ahead import GainsAhead
    from planner.search.hops import HOP_MODELS, Hops, hop_moves
    from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M, PathSearch
    from planner.search.kernels import (
        Keepout,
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
        reference_fit_segments,
        reference_scaled_limits,
        reference_within_limits,
        scaled_limits,
        stop_segments,
        within_limits,
    )
    from planner.search.safety import (
        CLEARANCE_SLACK_M,
        COARSE_MIN_SAMPLES,
        FINE_MIN_SAMPLES,
        MAX_SAMPLES,
        SEPARATION_SLACK_M,
        SafetyChecker,
    )
    from planner.search.search_types import (
        ClearanceFn,
        ContributionSource,
        SearchResult,
        StartState,
        Step,
    )

__all__ = [
    "CLEARANCE_SLACK_M",
    "COARSE_MIN_SAMPLES",
    "FINE_MIN_SAMPLES",
    "HOP_MODELS",
    "MAX_SAMPLES",
    "SEPARATION_SLACK_M",
    "TARGET_CLEARANCE_MARGIN_M",
    "ClearanceFn",
    "ContributionCache",
    "ContributionSource",
    "GainsAhead",
    "Hops",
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
    "hop_moves",
    "hover_safe",
    "jerk_energy",
    "min_distance_to_others",
    "nominal_time",
    "quintic_coeffs",
    "reference_fit_segments",
    "reference_scaled_limits",
    "reference_segment_boxes",
    "reference_within_limits",
    "scaled_limits",
    "segment_boxes",
    "speed_bounds",
    "stop_segments",
    "within_limits",
]

_LAZY = {
    "CLEARANCE_SLACK_M": "planner.search.safety",
    "COARSE_MIN_SAMPLES": "planner.search.safety",
    "FINE_MIN_SAMPLES": "planner.search.safety",
    "HOP_MODELS": "planner.search.hops",
    "MAX_SAMPLES": "planner.search.safety",
    "SEPARATION_SLACK_M": "planner.search.safety",
    "TARGET_CLEARANCE_MARGIN_M": "planner.search.hybrid_astar",
    "ClearanceFn": "planner.search.search_types",
    "ContributionCache": "planner.search.contributions",
    "ContributionSource": "planner.search.search_types",
    "GainsAhead": "planner.search.gain_ahead",
    "Hops": "planner.search.hops",
    "Keepout": "planner.search.kernels",
    "PathSearch": "planner.search.hybrid_astar",
    "SafetyChecker": "planner.search.safety",
    "SearchResult": "planner.search.search_types",
    "StartState": "planner.search.search_types",
    "Step": "planner.search.search_types",
    "Timeline": "planner.search.kernels",
    "cruise_velocity": "planner.search.kernels",
    "evaluate": "planner.search.kernels",
    "fit_segments": "planner.search.kernels",
    "geometric_energy": "planner.search.kernels",
    "hop_moves": "planner.search.hops",
    "hover_safe": "planner.search.kernels",
    "jerk_energy": "planner.search.kernels",
    "min_distance_to_others": "planner.search.kernels",
    "nominal_time": "planner.search.kernels",
    "quintic_coeffs": "planner.search.kernels",
    "reference_fit_segments": "planner.search.kernels",
    "reference_scaled_limits": "planner.search.kernels",
    "reference_segment_boxes": "planner.search.boxes",
    "reference_within_limits": "planner.search.kernels",
    "scaled_limits": "planner.search.kernels",
    "segment_boxes": "planner.search.boxes",
    "speed_bounds": "planner.search.boxes",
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
