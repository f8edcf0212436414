"""The hybrid-A* search that grows each vehicle's quintic trajectory.

Modules: hybrid_astar, hops (the hop model), contributions (the cache of the candidates' c),
kernels (numpy), safety (the safe-move check), and the compiled kernels (numba, each the same bits
as its numpy twin): compiled_fit (the quintic time fit), compiled_safety (the sampled safety
test), jit (how they are compiled and cached).
"""

# The public face of planner.search: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.search.boxes import reference_segment_boxes, segment_boxes, speed_bounds
    from planner.search.compiled_fit import fit_segments_jit
    from planner.search.compiled_safety import (
        PackedTimelines,
        keepout_rows,
        sample_points,
        sampled_bounds,
    )
    from planner.search.contributions import YAW_MEMO_SIZE, ContributionCache
    from planner.search.gain_ahead import GainsAhead
    from planner.search.hops import HOP_MODELS, Hops, hop_moves
    from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M, PathSearch
    from planner.search.jit import kernel_array, kernel_ready, njit, reference_kernel_ready
    from planner.search.kernel_warmup import KernelWarmup, warm_kernels
    from planner.search.kernels import (
        LIMIT_MARGIN,
        LIMIT_SAMPLES,
        NOMINAL_MIN_S,
        Keepout,
        Timeline,
        column_distance,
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
    from planner.search.roof_views import RoofViews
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
    from planner.search.view_attractors import CommittedViews, ViewAttractors

__all__ = [
    "CLEARANCE_SLACK_M",
    "COARSE_MIN_SAMPLES",
    "FINE_MIN_SAMPLES",
    "HOP_MODELS",
    "LIMIT_MARGIN",
    "LIMIT_SAMPLES",
    "MAX_SAMPLES",
    "NOMINAL_MIN_S",
    "SEPARATION_SLACK_M",
    "TARGET_CLEARANCE_MARGIN_M",
    "YAW_MEMO_SIZE",
    "ClearanceFn",
    "CommittedViews",
    "ContributionCache",
    "ContributionSource",
    "GainsAhead",
    "Hops",
    "Keepout",
    "KernelWarmup",
    "PackedTimelines",
    "PathSearch",
    "RoofViews",
    "SafetyChecker",
    "SearchResult",
    "StartState",
    "Step",
    "Timeline",
    "ViewAttractors",
    "column_distance",
    "cruise_velocity",
    "evaluate",
    "fit_segments",
    "fit_segments_jit",
    "geometric_energy",
    "hop_moves",
    "hover_safe",
    "jerk_energy",
    "keepout_rows",
    "kernel_array",
    "kernel_ready",
    "min_distance_to_others",
    "njit",
    "nominal_time",
    "quintic_coeffs",
    "reference_fit_segments",
    "reference_kernel_ready",
    "reference_scaled_limits",
    "reference_segment_boxes",
    "reference_within_limits",
    "sample_points",
    "sampled_bounds",
    "scaled_limits",
    "segment_boxes",
    "speed_bounds",
    "stop_segments",
    "warm_kernels",
    "within_limits",
]

_LAZY = {
    "CLEARANCE_SLACK_M": "planner.search.safety",
    "COARSE_MIN_SAMPLES": "planner.search.safety",
    "FINE_MIN_SAMPLES": "planner.search.safety",
    "HOP_MODELS": "planner.search.hops",
    "LIMIT_MARGIN": "planner.search.kernels",
    "LIMIT_SAMPLES": "planner.search.kernels",
    "MAX_SAMPLES": "planner.search.safety",
    "NOMINAL_MIN_S": "planner.search.kernels",
    "SEPARATION_SLACK_M": "planner.search.safety",
    "TARGET_CLEARANCE_MARGIN_M": "planner.search.hybrid_astar",
    "YAW_MEMO_SIZE": "planner.search.contributions",
    "ClearanceFn": "planner.search.search_types",
    "CommittedViews": "planner.search.view_attractors",
    "ContributionCache": "planner.search.contributions",
    "ContributionSource": "planner.search.search_types",
    "GainsAhead": "planner.search.gain_ahead",
    "Hops": "planner.search.hops",
    "Keepout": "planner.search.kernels",
    "KernelWarmup": "planner.search.kernel_warmup",
    "PackedTimelines": "planner.search.compiled_safety",
    "PathSearch": "planner.search.hybrid_astar",
    "RoofViews": "planner.search.roof_views",
    "SafetyChecker": "planner.search.safety",
    "SearchResult": "planner.search.search_types",
    "StartState": "planner.search.search_types",
    "Step": "planner.search.search_types",
    "Timeline": "planner.search.kernels",
    "ViewAttractors": "planner.search.view_attractors",
    "column_distance": "planner.search.kernels",
    "cruise_velocity": "planner.search.kernels",
    "evaluate": "planner.search.kernels",
    "fit_segments": "planner.search.kernels",
    "fit_segments_jit": "planner.search.compiled_fit",
    "geometric_energy": "planner.search.kernels",
    "hop_moves": "planner.search.hops",
    "hover_safe": "planner.search.kernels",
    "jerk_energy": "planner.search.kernels",
    "keepout_rows": "planner.search.compiled_safety",
    "kernel_array": "planner.search.jit",
    "kernel_ready": "planner.search.jit",
    "min_distance_to_others": "planner.search.kernels",
    "njit": "planner.search.jit",
    "nominal_time": "planner.search.kernels",
    "quintic_coeffs": "planner.search.kernels",
    "reference_fit_segments": "planner.search.kernels",
    "reference_kernel_ready": "planner.search.jit",
    "reference_scaled_limits": "planner.search.kernels",
    "reference_segment_boxes": "planner.search.boxes",
    "reference_within_limits": "planner.search.kernels",
    "sample_points": "planner.search.compiled_safety",
    "sampled_bounds": "planner.search.compiled_safety",
    "scaled_limits": "planner.search.kernels",
    "segment_boxes": "planner.search.boxes",
    "speed_bounds": "planner.search.boxes",
    "stop_segments": "planner.search.kernels",
    "warm_kernels": "planner.search.kernel_warmup",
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
