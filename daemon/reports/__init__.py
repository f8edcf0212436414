"""The mission report and the plan / inspect pictures.

Modules: fig_inspect, fig_plan, fig_report, report, report_data.
"""

# The public face of daemon.reports: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.reports.fig_inspect import write_inspect_png
    from daemon.reports.fig_plan import (
        LIMIT_DT_S,
        MAX_FACES_3D,
        MAX_LIMIT_SAMPLES,
        MIN_Z_ASPECT,
        PAD_FRACTION,
        PAD_MIN_M,
        Z_TICKS,
        ZOOM_3D,
        plan_figure,
        plan_limits,
        render_plan,
    )
    from daemon.reports.fig_report import (
        COLOURS,
        DPI,
        build_figure,
        per_vehicle_rows,
        render_html,
        render_png,
        summary_figures,
    )
    from daemon.reports.report import build_report
    from daemon.reports.report_data import (
        PLAN_SAMPLE_S,
        REPORT_HTML,
        REPORT_PNG,
        SEPARATION_GRID_S,
        MissionData,
        ReportError,
        Track,
        as_float,
        capture_points,
        flown_separation,
        load_mission,
        parse_track,
        planned_separation,
        record_period_s,
        rlm_before_after,
        scene_buildings,
    )
    from daemon.reports.sortie_rows import SORTIE_HEAD

__all__ = [
    "COLOURS",
    "DPI",
    "LIMIT_DT_S",
    "MAX_FACES_3D",
    "MAX_LIMIT_SAMPLES",
    "MIN_Z_ASPECT",
    "PAD_FRACTION",
    "PAD_MIN_M",
    "PLAN_SAMPLE_S",
    "REPORT_HTML",
    "REPORT_PNG",
    "SEPARATION_GRID_S",
    "SORTIE_HEAD",
    "ZOOM_3D",
    "Z_TICKS",
    "MissionData",
    "ReportError",
    "Track",
    "as_float",
    "build_figure",
    "build_report",
    "capture_points",
    "flown_separation",
    "load_mission",
    "parse_track",
    "per_vehicle_rows",
    "plan_figure",
    "plan_limits",
    "planned_separation",
    "record_period_s",
    "render_html",
    "render_plan",
    "render_png",
    "rlm_before_after",
    "scene_buildings",
    "summary_figures",
    "write_inspect_png",
]

_LAZY = {
    "COLOURS": "daemon.reports.fig_report",
    "DPI": "daemon.reports.fig_report",
    "LIMIT_DT_S": "daemon.reports.fig_plan",
    "MAX_FACES_3D": "daemon.reports.fig_plan",
    "MAX_LIMIT_SAMPLES": "daemon.reports.fig_plan",
    "MIN_Z_ASPECT": "daemon.reports.fig_plan",
    "PAD_FRACTION": "daemon.reports.fig_plan",
    "PAD_MIN_M": "daemon.reports.fig_plan",
    "PLAN_SAMPLE_S": "daemon.reports.report_data",
    "REPORT_HTML": "daemon.reports.report_data",
    "REPORT_PNG": "daemon.reports.report_data",
    "SEPARATION_GRID_S": "daemon.reports.report_data",
    "SORTIE_HEAD": "daemon.reports.sortie_rows",
    "ZOOM_3D": "daemon.reports.fig_plan",
    "Z_TICKS": "daemon.reports.fig_plan",
    "MissionData": "daemon.reports.report_data",
    "ReportError": "daemon.reports.report_data",
    "Track": "daemon.reports.report_data",
    "as_float": "daemon.reports.report_data",
    "build_figure": "daemon.reports.fig_report",
    "build_report": "daemon.reports.report",
    "capture_points": "daemon.reports.report_data",
    "flown_separation": "daemon.reports.report_data",
    "load_mission": "daemon.reports.report_data",
    "parse_track": "daemon.reports.report_data",
    "per_vehicle_rows": "daemon.reports.fig_report",
    "plan_figure": "daemon.reports.fig_plan",
    "plan_limits": "daemon.reports.fig_plan",
    "planned_separation": "daemon.reports.report_data",
    "record_period_s": "daemon.reports.report_data",
    "render_html": "daemon.reports.fig_report",
    "render_plan": "daemon.reports.fig_plan",
    "render_png": "daemon.reports.fig_report",
    "rlm_before_after": "daemon.reports.report_data",
    "scene_buildings": "daemon.reports.report_data",
    "summary_figures": "daemon.reports.fig_report",
    "write_inspect_png": "daemon.reports.fig_inspect",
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
