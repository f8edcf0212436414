"""The comparison plans: the paper's baselines and oblique photography as users fly it.

Modules: oblique, paper, tour.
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
        EDGE_PROBE_SPACING_M,
        EDGE_PROBES,
        START_DELAY_STEP_S,
        TSP_MAX_VIEWS,
        TSP_SAMPLE,
        Leg,
        finish_plan,
        split_legs,
        tsp_plan,
        tsp_plans_at,
    )
    from planner.baselines.tour import TWO_OPT_MAX_PASSES, open_tour

__all__ = [
    "EDGE_PROBES",
    "EDGE_PROBE_SPACING_M",
    "START_DELAY_STEP_S",
    "TSP_MAX_VIEWS",
    "TSP_SAMPLE",
    "TWO_OPT_MAX_PASSES",
    "Leg",
    "ObliqueParams",
    "clear_line_z",
    "finish_plan",
    "oblique_plan",
    "oblique_survey",
    "open_tour",
    "roof_level_m",
    "split_legs",
    "survey_altitude_m",
    "tsp_plan",
    "tsp_plans_at",
]

_LAZY = {
    "EDGE_PROBES": "planner.baselines.paper",
    "EDGE_PROBE_SPACING_M": "planner.baselines.paper",
    "START_DELAY_STEP_S": "planner.baselines.paper",
    "TSP_MAX_VIEWS": "planner.baselines.paper",
    "TSP_SAMPLE": "planner.baselines.paper",
    "TWO_OPT_MAX_PASSES": "planner.baselines.tour",
    "Leg": "planner.baselines.paper",
    "ObliqueParams": "planner.baselines.oblique",
    "clear_line_z": "planner.baselines.oblique",
    "finish_plan": "planner.baselines.paper",
    "oblique_plan": "planner.baselines.oblique",
    "oblique_survey": "planner.baselines.oblique",
    "open_tour": "planner.baselines.tour",
    "roof_level_m": "planner.baselines.oblique",
    "split_legs": "planner.baselines.paper",
    "survey_altitude_m": "planner.baselines.oblique",
    "tsp_plan": "planner.baselines.paper",
    "tsp_plans_at": "planner.baselines.paper",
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
