"""The pictures, tables and HTML page of the mission report (``daemon.reports.report``).

matplotlib with the Agg backend (no display). One figure, 3 x 3 panels: top view (planned
against flown, captures, buildings), side view, RLM before and after, separation and tracking
error against time, and the summary table. The HTML page embeds the same PNG (base64) and the
tables as HTML.
"""

from __future__ import annotations

import base64
import html
import io
import math
import textwrap
from typing import Any

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.axes import Axes
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure

from daemon.reports.report_data import (
    PLAN_SAMPLE_S,
    MissionData,
    as_float,
    capture_points,
    flown_separation,
    planned_separation,
)
from daemon.reports.sortie_rows import sortie_rows
from planner.arrays import FloatArray

DPI = 80
COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red", "tab:purple", "tab:brown",
           "tab:pink", "tab:olive", "tab:cyan")


def _colour(i: int) -> str:
    return COLOURS[i % len(COLOURS)]


def _vehicle_ids(data: MissionData) -> list[str]:
    ids = [v.id for v in data.plan.vehicles] if data.plan is not None else []
    return ids + sorted(v for v in data.tracks if v not in ids)


def _buildings(ax: Axes, buildings: Any, view: str) -> None:
    if buildings is None or len(buildings.faces) == 0:
        return
    tris = np.asarray(buildings.triangles)
    if view == "top":
        nz = np.asarray(buildings.face_normals)[:, 2]
        polys = tris[nz > 0.2][:, :, :2]
    else:
        ny = np.asarray(buildings.face_normals)[:, 1]
        polys = tris[np.abs(ny) > 0.2][:, :, [0, 2]]
    if len(polys):
        ax.add_collection(PolyCollection(list(polys), facecolors=(0.6, 0.6, 0.6, 0.35),
                                         edgecolors="none", zorder=0))


def _trajectories(ax: Axes, data: MissionData, buildings: Any, view: str) -> None:
    j = 1 if view == "top" else 2
    _buildings(ax, buildings, view)
    caps = capture_points(data.captures)
    for i, vid in enumerate(_vehicle_ids(data)):
        c = _colour(i)
        vp = None
        if data.plan is not None:
            vp = next((v for v in data.plan.vehicles if v.id == vid), None)
        if vp is not None:
            _, p = vp.trajectory.sample(PLAN_SAMPLE_S)
            ax.plot(p[:, 0], p[:, j], "--", color=c, lw=0.9, alpha=0.9, zorder=3,
                    label=f"{vid} planned")
            if vp.captures:
                cp = np.array([np.asarray(k.pos_enu, dtype=float) for k in vp.captures])
                ax.plot(cp[:, 0], cp[:, j], "o", ms=4, mfc="none", color=c)
            la = np.asarray(vp.launch_enu, dtype=float)
            ax.plot(la[0], la[j], "^", color=c, ms=7)
        tr = data.tracks.get(vid)
        if tr is not None:
            ax.plot(tr.pos_enu[:, 0], tr.pos_enu[:, j], "-", color=c, lw=1.4,
                    label=f"{vid} flown")
        act = caps.get(vid, {}).get("actual")
        if act is not None and len(act):
            ax.plot(act[:, 0], act[:, j], "x", color="black", ms=4, mew=1.0)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)" if view == "top" else "up (m)")
    if view == "top":
        ax.set_aspect("equal", adjustable="datalim")
        ax.set_title("top view: planned (dashed) vs flown; o planned, x actual captures")
    else:
        ax.set_title("side view (looking north)")
    ax.grid(alpha=0.3)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7, ncol=2, loc="best")


def _rlm(ax: Axes, rl: dict[str, Any], which: str, vmax: float) -> None:
    if not rl.get("ok"):
        reason = textwrap.fill(str(rl.get("reason", "")), 40)
        ax.text(0.5, 0.5, f"RLM not available:\n{reason}", ha="center", va="center",
                fontsize=9, transform=ax.transAxes)
        ax.set_axis_off()
        return
    lmap = rl[which]
    x0, x1, y0, y1 = lmap.extent_xy()
    im = ax.imshow(lmap.values.T, origin="lower", extent=(x0, x1, y0, y1), cmap="viridis",
                   vmin=0.0, vmax=vmax, interpolation="nearest")
    bld = rl.get("buildings")
    if bld is not None and len(bld.faces):
        nz = np.asarray(bld.face_normals)[:, 2]
        roofs = np.asarray(bld.triangles)[nz > 0.2][:, :, :2]
        ax.add_collection(PolyCollection(list(roofs), facecolors=(1, 1, 1, 0.15),
                                         edgecolors=(1, 1, 1, 0.3), linewidths=0.2))
    cov = rl["coverage_before"] if which == "before" else rl["coverage_after"]
    what = "before the mission" if which == "before" else \
        f"after {rl['n_views']} captures ({rl['source']})"
    ax.set_title(f"RLM {what}\ncoverage {cov:.1%}", fontsize=9)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal")
    plt.colorbar(im, ax=ax, shrink=0.8, label="loss (eq. 9)")


def _separation(ax: Axes, data: MissionData) -> None:
    t, d = flown_separation(data.tracks)
    if len(t):
        ax.plot(t, d, color="tab:blue", lw=1.2, label="flown (airborne pairs)")
    ax.axhline(data.d_safe_m, color="red", ls="--", lw=1.0, label=f"d_safe {data.d_safe_m:g} m")
    if data.plan is not None:
        tp, dp = planned_separation(data.plan)
        t_off = _clock_start(data)
        if len(tp) and (t_off is not None or not len(t)):
            ax.plot(tp + (t_off or 0.0), dp, color="gray", ls=":", lw=1.0, label="planned")
    ax.set_xlabel("time (s)")
    ax.set_ylabel("min separation (m)")
    ax.set_title("separation over time")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if not len(t):
        ax.text(0.5, 0.5, "fewer than two vehicles with telemetry", ha="center",
                transform=ax.transAxes)


def _clock_start(data: MissionData) -> float | None:
    """Time (report axis) at which the mission clock started: first record with mission t > 0."""
    best: float | None = None
    for tr in data.tracks.values():
        idx = np.nonzero(tr.mission_t_s > 0)[0]
        if len(idx):
            k = int(idx[0])
            t0 = float(tr.t_s[k] - tr.mission_t_s[k])
            best = t0 if best is None else min(best, t0)
    return best


def _tracking(ax: Axes, data: MissionData) -> None:
    any_ = False
    for i, vid in enumerate(_vehicle_ids(data)):
        tr = data.tracks.get(vid)
        if tr is None:
            continue
        ok = np.isfinite(tr.tracking_error_m)
        if ok.any():
            any_ = True
            ax.plot(tr.t_s[ok], tr.tracking_error_m[ok], ".", ms=1.5, color=_colour(i),
                    label=vid)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("tracking error (m)")
    ax.set_title("tracking error (telemetry vs plan)")
    ax.grid(alpha=0.3)
    ax.set_ylim(bottom=0)
    if any_:
        ax.legend(fontsize=7, markerscale=6)
    else:
        ax.text(0.5, 0.5, "no tracking error recorded", ha="center", transform=ax.transAxes)


def _table(ax: Axes, rows: list[tuple[str, str]]) -> None:
    ax.set_axis_off()
    tab = ax.table(cellText=[[a, b] for a, b in rows], colWidths=[0.5, 0.62],
                   loc="upper center", cellLoc="left")
    tab.auto_set_font_size(False)
    tab.set_fontsize(8)
    tab.scale(1.0, 1.1)
    ax.set_title("summary", fontsize=10)


def build_figure(data: MissionData, rl: dict[str, Any], rows: list[tuple[str, str]],
                 buildings: Any) -> Figure:
    fig = plt.figure(figsize=(17.0, 14.0), dpi=DPI)
    gs = fig.add_gridspec(3, 3, height_ratios=[1.25, 0.9, 0.85], hspace=0.35, wspace=0.28)
    _trajectories(fig.add_subplot(gs[0, 0:2]), data, buildings, "top")
    _trajectories(fig.add_subplot(gs[1, 0:2]), data, buildings, "side")
    vmax = float(rl["before"].values.max()) if rl.get("ok") else 1.0
    _rlm(fig.add_subplot(gs[0, 2]), rl, "before", vmax)
    _rlm(fig.add_subplot(gs[1, 2]), rl, "after", vmax)
    _separation(fig.add_subplot(gs[2, 0]), data)
    _tracking(fig.add_subplot(gs[2, 1]), data)
    _table(fig.add_subplot(gs[2, 2]), rows)
    scene = (data.plan.scene_name if data.plan is not None else None) or "?"
    fig.suptitle(f"reconfleet mission {data.directory.name}: scene {scene}", fontsize=14,
                 y=0.93)
    if data.notes:
        fig.text(0.02, 0.06, "\n".join(f"note: {n}" for n in data.notes[:4]), fontsize=8,
                 va="top")
    return fig


def render_png(data: MissionData, rl: dict[str, Any], rows: list[tuple[str, str]],
               buildings: Any) -> bytes:
    fig = build_figure(data, rl, rows, buildings)
    try:
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight")
        return buf.getvalue()
    finally:
        plt.close(fig)


# ---- tables -------------------------------------------------------------------------------
def _pct(x: FloatArray, q: float) -> float:
    x = x[np.isfinite(x)]
    return float(np.percentile(x, q)) if len(x) else math.nan


def summary_figures(data: MissionData, rlm: dict[str, Any] | None = None
                    ) -> list[tuple[str, str]]:
    """The rows of the summary table: (label, value)."""
    s = data.summary or {}
    fr = s.get("flight_result") or s.get("result") or {}
    rows: list[tuple[str, str]] = [("mission", data.directory.name)]
    outcome = (s.get("outcome") or s.get("phase") or fr.get("phase")
               or (data.state or {}).get("state") or "?")
    if not data.summary:
        outcome = f"{outcome} (unfinished)"
    rows.append(("outcome", str(outcome)))
    if data.plan is not None:
        rows.append(("scene", str(data.plan.scene_name or data.plan.scene_path or "?")))
        rows.append(("vehicles", str(len(data.plan.vehicles))))
        rows.append(("planned mission time", f"{data.plan.max_time_s:.1f} s"))
        length = sum(v.trajectory.length_m() for v in data.plan.vehicles)
        rows.append(("planned length", f"{length:.0f} m"))
    mt = [float(np.nanmax(t.mission_t_s)) for t in data.tracks.values()
          if np.isfinite(t.mission_t_s).any()]
    if mt:
        rows.append(("mission time flown", f"{max(mt):.1f} s"))
    span = [float(t.t_s[-1]) for t in data.tracks.values() if len(t.t_s)]
    if span:
        rows.append(("wall time (telemetry)", f"{max(span):.0f} s"))
    rows.append(("flown length", f"{sum(t.flown_length_m for t in data.tracks.values()):.0f} m"))
    taken = s.get("captures_taken", fr.get("captures_taken"))
    planned = s.get("captures_planned", fr.get("captures_planned"))
    if taken is None:
        taken = len(data.captures)
    if planned is None and data.plan is not None:
        planned = sum(len(v.captures) for v in data.plan.vehicles)
    rows.append(("captures taken/planned", f"{taken} / {planned if planned is not None else '?'}"))
    _, dsep = flown_separation(data.tracks)
    dmin = float(np.nanmin(dsep)) if np.isfinite(dsep).any() else math.nan
    rows.append(("min separation flown", f"{dmin:.1f} m (d_safe {data.d_safe_m:g} m)"
                 if math.isfinite(dmin) else "n/a"))
    if data.plan is not None:
        _, pd = planned_separation(data.plan)
        if len(pd):
            rows.append(("min separation planned", f"{float(np.min(pd)):.1f} m"))
    errs = np.concatenate([t.tracking_error_m for t in data.tracks.values()]) \
        if data.tracks else np.zeros(0)
    errs = errs[np.isfinite(errs)]
    if len(errs):
        rows.append(("tracking RMS/p95/max",
                     f"{math.sqrt(float(np.mean(errs ** 2))):.2f} / {_pct(errs, 95):.2f} / "
                     f"{float(np.max(errs)):.2f} m"))
    cerr = np.array([as_float(c.get("position_error_m")) for c in data.captures])
    if np.isfinite(cerr).any():
        rows.append(("capture pos. error p95", f"{_pct(cerr, 95):.2f} m"))
    if s.get("jerk_energy") is not None:
        rows.append(("jerk energy (telemetry)", f"{as_float(s['jerk_energy']):.1f} m^2/s^5"))
    used = [float(t.battery_pct[np.isfinite(t.battery_pct)][0] -
                  t.battery_pct[np.isfinite(t.battery_pct)][-1])
            for t in data.tracks.values() if np.isfinite(t.battery_pct).sum() > 1]
    if used:
        rows.append(("battery used (max)", f"{max(used):.1f} %"))
    if rlm and rlm.get("ok"):
        rows.append(("coverage before/after", f"{rlm['coverage_before']:.1%} / "
                     f"{rlm['coverage_after']:.1%} (h' >= {rlm['good_h']:g})"))
    warnings = sum(1 for e in data.events if e.get("level") in ("warning", "error")
                   or e.get("kind") in ("separation", "failsafe", "hold", "deadman", "fence"))
    rows.append(("events (warnings)", f"{len(data.events)} ({warnings})"))
    if s.get("error"):
        rows.append(("error", str(s["error"])[:80]))
    return rows


def per_vehicle_rows(data: MissionData) -> list[list[str]]:
    """Header + one row per vehicle for the HTML table."""
    head = ["vehicle", "flown m", "planned m", "captures", "tracking RMS m", "max m", "battery %"]
    rows = [head]
    by_cap: dict[str, int] = {}
    for c in data.captures:
        by_cap[str(c.get("vehicle"))] = by_cap.get(str(c.get("vehicle")), 0) + 1
    ids = sorted(set(data.tracks) | {v.id for v in (data.plan.vehicles if data.plan else [])})
    for vid in ids:
        tr = data.tracks.get(vid)
        vp = None
        if data.plan is not None:
            vp = next((v for v in data.plan.vehicles if v.id == vid), None)
        e = tr.tracking_error_m[np.isfinite(tr.tracking_error_m)] if tr is not None else \
            np.zeros(0)
        b = tr.battery_pct[np.isfinite(tr.battery_pct)] if tr is not None else np.zeros(0)
        rows.append([
            vid,
            f"{tr.flown_length_m:.0f}" if tr is not None else "-",
            f"{vp.trajectory.length_m():.0f}" if vp is not None else "-",
            f"{by_cap.get(vid, 0)} / {len(vp.captures) if vp is not None else '?'}",
            f"{math.sqrt(float(np.mean(e ** 2))):.2f}" if len(e) else "-",
            f"{float(np.max(e)):.2f}" if len(e) else "-",
            f"{b[0]:.0f} -> {b[-1]:.0f}" if len(b) else "-",
        ])
    return rows


def _html_table(rows: list[list[str]], head: bool) -> str:
    out = ["<table>"]
    for k, r in enumerate(rows):
        tag = "th" if head and k == 0 else "td"
        out.append("<tr>" + "".join(f"<{tag}>{html.escape(str(c))}</{tag}>" for c in r)
                   + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _sorties_html(data: MissionData) -> str:
    """The sortie table (daemon.reports.sortie_rows), or nothing for a mission without them."""
    rows = sortie_rows(data.events)
    if not rows:
        return ""
    return (f"<h2>Sorties ({len(rows) - 1})</h2>\n<p>Mission clock across sorties (swaps "
            "excluded); capture manifest numbered across sorties; battery used from the "
            "sortie's clock start to its end, planned from the energy model.</p>\n"
            + _html_table(rows, head=True))


def render_html(data: MissionData, rows: list[tuple[str, str]], vehicle_rows: list[list[str]],
                png: bytes, rl: dict[str, Any]) -> str:
    b64 = base64.b64encode(png).decode("ascii")
    warn = [e for e in data.events if e.get("level") in ("warning", "error")
            or e.get("kind") in ("separation", "failsafe", "hold", "deadman", "fence")]
    ev_rows = [["time (UTC)", "kind", "vehicle", "message"]] + [
        [str(e.get("utc", ""))[11:23], str(e.get("kind", "")), str(e.get("vehicle_id") or ""),
         str(e.get("message", ""))] for e in warn[-50:]]
    notes = "".join(f"<li>{html.escape(n)}</li>" for n in data.notes)
    title = f"reconfleet mission {data.directory.name}"
    return f"""<!doctype html>
<html><head><meta charset="utf-8"><title>{html.escape(title)}</title>
<style>body{{font-family:sans-serif;margin:1.5em}} table{{border-collapse:collapse;margin:1em 0}}
td,th{{border:1px solid #bbb;padding:2px 8px;font-size:90%}} th{{background:#eee}}
img{{max-width:100%}}</style></head><body>
<h1>{html.escape(title)}</h1>
<h2>Summary</h2>
{_html_table([[a, b] for a, b in rows], head=False)}
<h2>Vehicles</h2>
{_html_table(vehicle_rows, head=True)}
{_sorties_html(data)}
<h2>Figures</h2>
<p>Trajectories (planned dashed, flown solid; o planned and x actual captures), the
reconstructability loss map before and after ({html.escape(str(rl.get('reason', 'computed')) if
not rl.get('ok') else 'computed from the captures')}), separation against d_safe and the tracking
error over time.</p>
<img alt="mission report figures" src="data:image/png;base64,{b64}">
<h2>Warnings and safety events ({len(warn)})</h2>
{_html_table(ev_rows, head=True)}
{f"<h2>Notes</h2><ul>{notes}</ul>" if notes else ""}
</body></html>
"""
