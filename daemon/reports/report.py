"""The mission report: ``report.png`` and ``report.html`` in a mission directory.

``build_report(mission_dir)`` reads what a flight left behind (``fleet.mission.records`` layout:
plan.json,
telemetry-<vehicle>.jsonl, captures.json, events.jsonl, summary.json, state.json), computes the
report figures and writes both files atomically. It is called at the end of every mission (the
daemon and ``reconfleet fly``) and by ``reconfleet report MISSION_DIR``.

Figures (drawn by ``daemon.reports.fig_report``):

- planned (plan trajectories sampled every 0.2 s) against flown (telemetry, plan ENU) per vehicle,
  top view (east-north) and side view (east-up), planned capture points (o) and the actual
  capture positions from the manifest (x), the scene's buildings when the scene can be rebuilt;
- the reconstructability loss map (paper eq. 9, ``planner.recon.rlm.loss_map``) before the mission
  (no view) and after it: every capture of the manifest that has an actual pose is committed to a
  fresh ``planner.recon.reconstructability.ReconState`` (captures without one fall back to the
  planned pose), so
  "after" shows what was actually photographed. The coverage (fraction with h' >= good_h) is
  given for both. This needs the plan's scene (built-in name, or the mesh path with its sha256):
  ``rlm=False`` (``reconfleet report --no-rlm``) skips it; it costs about a second for the demo
  scene and tens of seconds for ``school``;
- the minimum separation over all airborne pairs against time, with d_safe (and the plan's own
  separation along mission time for comparison);
- the tracking error (telemetry against the plan's position now) against time;
- a table of the summary figures.

Telemetry records come in two shapes: ``FleetMission``'s (``t_s`` mission time, ``pos_enu``) and
the daemon's ``reconfleet.telemetry/1`` payloads (``mission_time_s``, ``pos_enu_m``, wall clock
``t_daemon_unix``). When a file holds both (the daemon records its payloads into the same
recorder the fleet writes to), the daemon's are used. The time axis is wall time since the first
record when records carry one (``t_daemon_unix`` or ``t_unix``), otherwise the record index
times the record period estimated from the mission clock (``record_period_s``; the recorder's
nominal rate, FlightTolerances.telemetry_rate_hz, when the clock hardly ran): approximate.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from daemon.reports.fig_report import per_vehicle_rows, render_html, render_png, summary_figures
from daemon.reports.report_data import (
    REPORT_HTML,
    REPORT_PNG,
    ReportError,
    load_mission,
    rlm_before_after,
    scene_buildings,
)
from planner import atomic

log = logging.getLogger(__name__)

__all__ = ["build_report"]


# ---- the report ---------------------------------------------------------------------------
def build_report(mission_dir: str | Path, rlm: bool = True) -> Path:
    """Write ``report.png`` and ``report.html`` into ``mission_dir``; returns the PNG's path.

    Raises ReportError when the directory is not a mission directory or the files cannot be
    written. Never raises for missing parts (no plan, no telemetry, an unfinished mission): the
    report says what is missing.
    """
    data = load_mission(mission_dir)
    rl: dict[str, Any] = {"ok": False, "reason": "skipped (--no-rlm)"}
    if rlm:
        try:
            rl = rlm_before_after(data)
        except Exception as err:  # a report must not fail a finished mission
            log.warning("RLM for the report failed: %s", err, exc_info=True)
            rl = {"ok": False, "reason": f"failed: {type(err).__name__}: {err}"}
    buildings = rl.get("buildings") if rl.get("ok") else scene_buildings(data)
    rows = summary_figures(data, rl)
    png = data.directory / REPORT_PNG
    try:
        png_bytes = render_png(data, rl, rows, buildings)
        atomic.write_bytes(png, png_bytes)
        html = render_html(data, rows, per_vehicle_rows(data), png_bytes, rl)
        atomic.write_bytes(data.directory / REPORT_HTML, html.encode("utf-8"))
    except OSError as err:
        raise ReportError(data.directory, f"cannot write the report ({err})") from err
    log.debug("report written to %s", png)
    return png
