"""Trajectories: the piecewise quintic type and its interface, builders, refit and one re-timing
rule.

Modules: build, polynomials, quintic, refit, retime, trajectory.
"""

# The public face of planner.traj: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.traj.build import extend, min_jerk_through, unwrap_yaw, with_yaw, yaw_profile
    from planner.traj.capture_spacing import (
        INTERVAL_SLACK_S,
        interval_clear,
        space_capture_knots,
        stretched_times,
    )
    from planner.traj.polynomials import (
        deriv_coeffs,
        hermite_matrix,
        jerk_gram,
        knot_energy_matrix,
        poly_max_unit,
        poly_sq_sum,
        polyval,
        scale_to_unit,
        shift_coeffs,
    )
    from planner.traj.quintic import (
        N_COEFF,
        ROWS,
        PiecewiseQuintic,
        Segment,
        TrajectoryLimitError,
        TrajState,
        concatenate,
        hold,
        normalised_energy,
        reference_jerk_energy,
    )
    from planner.traj.refit import (
        mid_captures,
        prefix_lengths,
        price_time,
        refit_limits,
        smooth_knots,
    )
    from planner.traj.retime import (
        RetimeParams,
        energy_at_time,
        geometric_path,
        retime_plan,
        retime_trajectory,
        retimed_figures,
    )

__all__ = [
    "INTERVAL_SLACK_S",
    "N_COEFF",
    "ROWS",
    "PiecewiseQuintic",
    "RetimeParams",
    "Segment",
    "TrajState",
    "TrajectoryLimitError",
    "concatenate",
    "deriv_coeffs",
    "energy_at_time",
    "extend",
    "geometric_path",
    "hermite_matrix",
    "hold",
    "interval_clear",
    "jerk_gram",
    "knot_energy_matrix",
    "mid_captures",
    "min_jerk_through",
    "normalised_energy",
    "poly_max_unit",
    "poly_sq_sum",
    "polyval",
    "prefix_lengths",
    "price_time",
    "reference_jerk_energy",
    "refit_limits",
    "retime_plan",
    "retime_trajectory",
    "retimed_figures",
    "scale_to_unit",
    "shift_coeffs",
    "smooth_knots",
    "space_capture_knots",
    "stretched_times",
    "unwrap_yaw",
    "with_yaw",
    "yaw_profile",
]

_LAZY = {
    "INTERVAL_SLACK_S": "planner.traj.capture_spacing",
    "N_COEFF": "planner.traj.quintic",
    "ROWS": "planner.traj.quintic",
    "PiecewiseQuintic": "planner.traj.quintic",
    "RetimeParams": "planner.traj.retime",
    "Segment": "planner.traj.quintic",
    "TrajState": "planner.traj.quintic",
    "TrajectoryLimitError": "planner.traj.quintic",
    "concatenate": "planner.traj.quintic",
    "deriv_coeffs": "planner.traj.polynomials",
    "energy_at_time": "planner.traj.retime",
    "extend": "planner.traj.build",
    "geometric_path": "planner.traj.retime",
    "hermite_matrix": "planner.traj.polynomials",
    "hold": "planner.traj.quintic",
    "interval_clear": "planner.traj.capture_spacing",
    "jerk_gram": "planner.traj.polynomials",
    "knot_energy_matrix": "planner.traj.polynomials",
    "mid_captures": "planner.traj.refit",
    "min_jerk_through": "planner.traj.build",
    "normalised_energy": "planner.traj.quintic",
    "poly_max_unit": "planner.traj.polynomials",
    "poly_sq_sum": "planner.traj.polynomials",
    "polyval": "planner.traj.polynomials",
    "prefix_lengths": "planner.traj.refit",
    "price_time": "planner.traj.refit",
    "reference_jerk_energy": "planner.traj.quintic",
    "refit_limits": "planner.traj.refit",
    "retime_plan": "planner.traj.retime",
    "retime_trajectory": "planner.traj.retime",
    "retimed_figures": "planner.traj.retime",
    "scale_to_unit": "planner.traj.polynomials",
    "shift_coeffs": "planner.traj.polynomials",
    "smooth_knots": "planner.traj.refit",
    "space_capture_knots": "planner.traj.capture_spacing",
    "stretched_times": "planner.traj.capture_spacing",
    "unwrap_yaw": "planner.traj.build",
    "with_yaw": "planner.traj.build",
    "yaw_profile": "planner.traj.build",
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
