"""The comparison plans: the paper's baselines and oblique photography as users fly it.

Modules: oblique, paper, tour, tsp, tsp_route.
"""

# The public face of planner.baselines: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.baselines.oblique import (
        ObliqueParams,
        clear_line_z,
        oblique_plan,
        oblique_survey,
        roof_level_m,
        survey_altitude_m,
    )
    from planner.baselines.paper import (
        START_DELAY_STEP_S,
        Leg,
        baseline_separation_m,
        finish_plan,
        launch_columns,
        split_legs,
        start_points,
    )
    from planner.baselines.tour import TWO_OPT_MAX_PASSES, open_tour
    from planner.baselines.tsp import (
        TSP_MAX_VIEWS,
        TSP_SAMPLE,
        TspSelection,
        tsp_plan,
        tsp_plans_at,
        tsp_select,
    )
    from planner.baselines.tsp_route import (
        EDGE_PROBE_SPACING_M,
        EDGE_PROBES,
        ENTRY_NODES,
        LINE_CLEAR_MARGIN_M,
        LINE_STEP_M,
        Roadmap,
    )

__all__ = [
    "EDGE_PROBES",
    "EDGE_PROBE_SPACING_M",
    "ENTRY_NODES",
    "LINE_CLEAR_MARGIN_M",
    "LINE_STEP_M",
    "START_DELAY_STEP_S",
    "TSP_MAX_VIEWS",
    "TSP_SAMPLE",
    "TWO_OPT_MAX_PASSES",
    "Leg",
    "ObliqueParams",
    "Roadmap",
    "TspSelection",
    "baseline_separation_m",
    "clear_line_z",
    "finish_plan",
    "launch_columns",
    "oblique_plan",
    "oblique_survey",
    "open_tour",
    "roof_level_m",
    "split_legs",
    "start_points",
    "survey_altitude_m",
    "tsp_plan",
    "tsp_plans_at",
    "tsp_select",
]

_LAZY = {
    "EDGE_PROBES": "planner.baselines.tsp_route",
    "EDGE_PROBE_SPACING_M": "planner.baselines.tsp_route",
    "ENTRY_NODES": "planner.baselines.tsp_route",
    "LINE_CLEAR_MARGIN_M": "planner.baselines.tsp_route",
    "LINE_STEP_M": "planner.baselines.tsp_route",
    "START_DELAY_STEP_S": "planner.baselines.paper",
    "TSP_MAX_VIEWS": "planner.baselines.tsp",
    "TSP_SAMPLE": "planner.baselines.tsp",
    "TWO_OPT_MAX_PASSES": "planner.baselines.tour",
    "Leg": "planner.baselines.paper",
    "ObliqueParams": "planner.baselines.oblique",
    "Roadmap": "planner.baselines.tsp_route",
    "TspSelection": "planner.baselines.tsp",
    "baseline_separation_m": "planner.baselines.paper",
    "clear_line_z": "planner.baselines.oblique",
    "finish_plan": "planner.baselines.paper",
    "launch_columns": "planner.baselines.paper",
    "oblique_plan": "planner.baselines.oblique",
    "oblique_survey": "planner.baselines.oblique",
    "open_tour": "planner.baselines.tour",
    "roof_level_m": "planner.baselines.oblique",
    "split_legs": "planner.baselines.paper",
    "start_points": "planner.baselines.paper",
    "survey_altitude_m": "planner.baselines.oblique",
    "tsp_plan": "planner.baselines.tsp",
    "tsp_plans_at": "planner.baselines.tsp",
    "tsp_select": "planner.baselines.tsp",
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
