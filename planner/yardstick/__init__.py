"""Measuring any plan from its file alone: metrics, held-out coverage, the figures every method is
compared on.

Modules: evaluate, figures, holdout, matched.
"""

# The public face of planner.yardstick: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.yardstick.evaluate import (
        METRIC_KEYS,
        ClearanceFn,
        capture_interval_problems,
        check_plan,
        evaluate_plan,
        measure_plan,
        plan_metrics,
        plan_params,
        scene_of_plan,
        scene_reload_args,
    )
    from planner.yardstick.figures import YARDSTICK_KEYS, yardstick_figures
    from planner.yardstick.holdout import (
        HoldoutParams,
        holdout_coverage,
        holdout_samples,
        plan_holdout,
    )
    from planner.yardstick.matched import Bracket, coverage_bracket, value_at_coverage

__all__ = [
    "METRIC_KEYS",
    "YARDSTICK_KEYS",
    "Bracket",
    "ClearanceFn",
    "HoldoutParams",
    "capture_interval_problems",
    "check_plan",
    "coverage_bracket",
    "evaluate_plan",
    "holdout_coverage",
    "holdout_samples",
    "measure_plan",
    "plan_holdout",
    "plan_metrics",
    "plan_params",
    "scene_of_plan",
    "scene_reload_args",
    "value_at_coverage",
    "yardstick_figures",
]

_LAZY = {
    "METRIC_KEYS": "planner.yardstick.evaluate",
    "YARDSTICK_KEYS": "planner.yardstick.figures",
    "Bracket": "planner.yardstick.matched",
    "ClearanceFn": "planner.yardstick.evaluate",
    "HoldoutParams": "planner.yardstick.holdout",
    "capture_interval_problems": "planner.yardstick.evaluate",
    "check_plan": "planner.yardstick.evaluate",
    "coverage_bracket": "planner.yardstick.matched",
    "evaluate_plan": "planner.yardstick.evaluate",
    "holdout_coverage": "planner.yardstick.holdout",
    "holdout_samples": "planner.yardstick.holdout",
    "measure_plan": "planner.yardstick.evaluate",
    "plan_holdout": "planner.yardstick.holdout",
    "plan_metrics": "planner.yardstick.evaluate",
    "plan_params": "planner.yardstick.evaluate",
    "scene_of_plan": "planner.yardstick.evaluate",
    "scene_reload_args": "planner.yardstick.evaluate",
    "value_at_coverage": "planner.yardstick.matched",
    "yardstick_figures": "planner.yardstick.figures",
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
