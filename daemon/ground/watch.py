"""``reconfleet watch``: a terminal view of a running daemon, over zenoh.

``WatchModel`` (daemon/ground/watch_model.py) collects what a ground station receives (status,
telemetry, progress, events, liveliness) from zenoh's threads under a lock; ``render`` turns
one consistent copy of it into a rich renderable; ``run_watch`` drives a ``rich.live.Live`` (or,
with ``live=False``, prints plain log lines: state changes, events, the daemon's liveliness and a
one-line summary every few seconds, for CI logs and non-terminals).

Shown per vehicle: state, flight mode, armed / in air, battery, position (plan ENU), speed,
tracking error, link and a capture progress bar; for the mission: state and reason, mission
clock and rate, planning progress, the total capture bar; the current minimum separation between
airborne vehicles (computed from the latest telemetry positions, not older than ``stale_s``)
against d_safe and the monitor's pause threshold (d_safe + separation_margin_m, both from the
status payload's ``safety`` block: ``SeparationLimits``; no local default), and the mission's
minimum so far; the latest events.

The daemon's disappearance is seen through its liveliness token (``alive/daemon``): when it goes
the view says DAEMON GONE with the time since and keeps the last known state greyed; when it
returns, the current status is fetched at once.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

from rich.console import Console, Group, RenderableType
from rich.panel import Panel
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from daemon.ground.watch_model import ACTIVE_STATES, TERMINAL_STATES, SeparationLimits, WatchModel

__all__ = ["ACTIVE_STATES", "TERMINAL_STATES", "PlainPrinter", "WatchModel", "attach", "render",
           "run_watch", "summary_line"]

log = logging.getLogger(__name__)

LEVEL_STYLE = {"error": "bold red", "warning": "yellow", "info": "white", "debug": "dim"}


def _fmt(x: Any, fmt: str = "{:.1f}", none: str = "-") -> str:
    if isinstance(x, bool) or not isinstance(x, int | float) or not math.isfinite(x):
        return none
    return fmt.format(x)


def _clock(t: Any) -> str:
    if not isinstance(t, int | float) or not math.isfinite(t):
        return "--:--"
    m, s = divmod(max(0.0, float(t)), 60.0)
    return f"{int(m):02d}:{s:04.1f}"


def _header(v: dict[str, Any]) -> RenderableType:
    st = v["status"] or {}
    now = v["now"]
    alive = v["daemon_alive"]
    since = now - v["daemon_change_s"] if v["daemon_change_s"] is not None else None
    t = Text()
    t.append(f"fleet {v['fleet_id']}", style="bold")
    if v["endpoint"]:
        t.append(f"  via {v['endpoint']}", style="dim")
    t.append("   ")
    if alive:
        t.append(" daemon alive ", style="bold black on green")
        if v["daemon_losses"]:
            t.append(f" (back after a loss, {v['daemon_losses']}x)", style="green")
    elif alive is False:
        t.append(f" DAEMON GONE {_fmt(since, '{:.0f}')} s ago ", style="bold white on red")
        t.append("  last known state below, not live", style="red")
    else:
        t.append(" waiting for the daemon (no liveliness token yet) ", style="black on yellow")
    t.append("\n")
    state = st.get("state", "?")
    style = {"EXECUTING": "bold green", "PAUSED": "bold yellow", "FAILED": "bold red",
             "ABORTED": "bold red", "RETURNING": "bold cyan", "LANDED": "bold blue",
             "RECOVERING": "bold magenta"}.get(
                 str(state), "bold")
    if alive is False:
        style = "dim"
    t.append("mission ")
    t.append(f"{state}", style=style)
    if st.get("aborting"):
        t.append(" (aborting)", style="red")
    if st.get("reason"):
        t.append(f"  {st['reason']}", style="dim")
    t.append(f"\nclock {_clock(st.get('mission_time_s'))}")
    rate = st.get("clock_rate")
    if isinstance(rate, int | float):
        t.append(f"  rate {rate:.2f}")
    plan = st.get("plan") or {}
    if isinstance(plan.get("duration_s"), int | float):
        t.append(f" / {_clock(plan['duration_s'])} planned")
    if st.get("mission_id"):
        t.append(f"   mission {st['mission_id']}", style="dim")
    if st.get("fleet_phase") and str(st["fleet_phase"]) not in str(st.get("reason") or ""):
        t.append(f"   fleet phase {st['fleet_phase']}", style="dim")
    planning = st.get("planning") or (v["progress"] or {}).get("planning")
    if isinstance(planning, dict) and planning.get("running"):
        t.append(f"\nplanning {planning.get('scene', '')}: round {planning.get('round', 0)}, "
                 f"coverage {_fmt(planning.get('coverage'), '{:.1%}')}, "
                 f"{_fmt(planning.get('elapsed_s'), '{:.0f}')} s - {planning.get('message', '')}",
                 style="cyan")
    if st.get("last_error"):
        t.append(f"\nerror: {st['last_error']}", style="red")
    if v.get("foreign_samples"):
        last = v.get("foreign_last") or {}
        t.append(f"\n{v['foreign_samples']} samples from another session than the daemon "
                 f"{st.get('daemon_zid', '?')} dropped (last: {last.get('schema', '?')} from "
                 f"{last.get('daemon_zid', '?')}): someone else publishes on this fleet's keys",
                 style="bold red")
    return t


def _captures(v: dict[str, Any], vid: str) -> tuple[int, int]:
    caps = ((v["progress"] or {}).get("captures") or {}).get("vehicles") or {}
    if vid in caps:
        return int(caps[vid].get("done") or 0), int(caps[vid].get("planned") or 0)
    sv = ((v["status"] or {}).get("vehicles") or {}).get(vid) or {}
    return int(sv.get("captures_done") or 0), int(sv.get("captures_planned") or 0)


def _vehicles(v: dict[str, Any]) -> RenderableType:
    st = v["status"] or {}
    ids = list((st.get("vehicles") or {}).keys())
    ids += sorted(k for k in v["telemetry"] if k not in ids)
    tab = Table(expand=False, pad_edge=False, header_style="bold")
    for col, just in (("vehicle", "left"), ("state", "left"), ("mode", "left"),
                      ("air", "center"), ("batt %", "right"), ("E / N / U m", "right"),
                      ("speed", "right"), ("track err", "right"), ("link", "center"),
                      ("captures", "left")):
        tab.add_column(col, justify=just, no_wrap=True)  # type: ignore[arg-type]
    dead = v["daemon_alive"] is False
    for vid in ids:
        sv = (st.get("vehicles") or {}).get(vid) or {}
        tm, rx = v["telemetry"].get(vid, ({}, None))
        age = v["now"] - rx if rx is not None else None
        stale = age is None or age > v["stale_s"]
        pos = tm.get("pos_enu_m") if not stale or tm else None
        pos_s = " ".join(_fmt(x, "{:6.1f}") for x in pos[:3]) if isinstance(pos, list) else "-"
        vel = tm.get("vel_enu_mps")
        spd = math.hypot(*[x for x in vel[:3] if isinstance(x, int | float)]) \
            if isinstance(vel, list) else None
        batt = tm.get("battery_pct", sv.get("battery_pct"))
        done, planned = _captures(v, vid)
        bar = Table.grid(padding=(0, 1))
        bar.add_row(ProgressBar(total=max(planned, 1), completed=done, width=16),
                    Text(f"{done}/{planned}"))
        air = "air" if tm.get("in_air", sv.get("in_air")) else \
            ("armed" if tm.get("armed", sv.get("armed")) else "gnd")
        link = tm.get("link_ok")
        link_t = Text("ok", style="green") if link else (
            Text("LOST", style="bold red") if link is False else Text("-"))
        if stale and rx is not None:
            link_t = Text(f"{age:.0f}s old", style="yellow")
        batt_style = "red" if isinstance(batt, int | float) and batt < 30 else ""
        err = tm.get("tracking_error_m")
        err_style = "yellow" if isinstance(err, int | float) and err > 1.0 else ""
        row_style = "dim" if dead or stale else ""
        tab.add_row(vid, str(tm.get("state") or sv.get("state") or "-"),
                    str(tm.get("flight_mode") or sv.get("flight_mode") or "-"), air,
                    Text(_fmt(batt, "{:.0f}"), style=batt_style), pos_s, _fmt(spd, "{:.1f}"),
                    Text(_fmt(err, "{:.2f}"), style=err_style), link_t, bar, style=row_style)
    return tab


def _separation(v: dict[str, Any]) -> RenderableType:
    st = v["status"] or {}
    lim = SeparationLimits.from_status(st)
    t = Text("min separation now: ")
    sep = v["sep_now"]
    if sep is None:
        t.append("- (fewer than two vehicles in the air)", style="dim")
    else:
        pair = v["sep_pair"]
        t.append(f"{sep:.1f} m", style=lim.style(sep))
        if pair:
            t.append(f" ({pair[0]}-{pair[1]})")
    if lim.d_safe_m is None:
        t.append("   d_safe unknown (not in the status)", style="yellow")
    else:
        t.append(f"   d_safe {lim.d_safe_m:g} m")
        if lim.pause_below_m is not None:
            t.append(f", pause below {lim.pause_below_m:g} m")
        if lim.plan_d_safe_m is not None and lim.plan_d_safe_m != lim.d_safe_m:
            t.append(f" (plan: d_safe {lim.plan_d_safe_m:g} m)")
    ms = st.get("min_separation_m")
    if isinstance(ms, int | float):
        t.append(f"   mission minimum {ms:.1f} m")
    elif math.isfinite(v["min_sep_seen_m"]):
        t.append(f"   minimum seen {v['min_sep_seen_m']:.1f} m")
    caps = (v["progress"] or {}).get("captures") or {}
    if caps.get("planned"):
        t.append(f"   captures {caps.get('done', 0)}/{caps['planned']}")
    return t


def _events(v: dict[str, Any]) -> RenderableType:
    tab = Table.grid(padding=(0, 1))
    for ev in v["events"]:
        ts = ev.get("t_unix")
        when = time.strftime("%H:%M:%S", time.localtime(ts)) if isinstance(ts, int | float) \
            else "--:--:--"
        style = LEVEL_STYLE.get(str(ev.get("level")), "white")
        who = ev.get("vehicle_id") or ""
        tab.add_row(Text(when, style="dim"), Text(str(ev.get("kind", "")), style=style),
                    Text(str(who)), Text(str(ev.get("message", ""))[:110], style=style))
    if not v["events"]:
        tab.add_row(Text("no events yet", style="dim"))
    return tab


def render(v: dict[str, Any]) -> RenderableType:
    """The whole view from ``WatchModel.copy()``."""
    border = "red" if v["daemon_alive"] is False else "blue"
    return Group(
        Panel(_header(v), title="reconfleet watch", border_style=border),
        _vehicles(v),
        _separation(v),
        Panel(_events(v), title="latest events", border_style="dim"),
    )


# ---- plain lines ----------------------------------------------------------------------------
class PlainPrinter:
    """Log lines for non-terminals: changes and events as they come, a summary every period."""

    def __init__(self, console: Console, period_s: float = 5.0) -> None:
        self.console = console
        self.period_s = period_s
        self._last_summary = -math.inf
        self._state: str | None = None
        self._alive: bool | None = None
        self._events_seen: set[tuple[Any, Any]] = set()

    def update(self, v: dict[str, Any]) -> None:
        st = v["status"] or {}
        stamp = time.strftime("%H:%M:%S")
        if v["daemon_alive"] != self._alive:
            self._alive = v["daemon_alive"]
            what = {True: "daemon alive", False: "DAEMON GONE", None: "waiting for the daemon"}
            self.console.print(f"{stamp} {what[self._alive]}", highlight=False)
        for ev in v["events"]:
            key = (ev.get("seq"), ev.get("t_unix"))
            if key in self._events_seen:
                continue
            self._events_seen.add(key)
            who = f" {ev['vehicle_id']}" if ev.get("vehicle_id") else ""
            self.console.print(f"{stamp} event {ev.get('level', 'info')} {ev.get('kind')}{who}: "
                               f"{ev.get('message', '')}", highlight=False, markup=False)
        if st.get("state") != self._state:
            self._state = st.get("state")
            self.console.print(f"{stamp} mission state {self._state}"
                               + (f" ({st.get('reason')})" if st.get("reason") else ""),
                               highlight=False, markup=False)
        if v["now"] - self._last_summary >= self.period_s and st:
            self._last_summary = v["now"]
            self.console.print(f"{stamp} {summary_line(v)}", highlight=False, markup=False)


def summary_line(v: dict[str, Any]) -> str:
    st = v["status"] or {}
    parts = [f"state {st.get('state', '?')}", f"clock {_clock(st.get('mission_time_s'))}"]
    for vid in (st.get("vehicles") or {}):
        tm = v["telemetry"].get(vid, ({}, None))[0]
        done, planned = _captures(v, vid)
        pos = tm.get("pos_enu_m")
        alt = _fmt(pos[2], "{:.0f}") if isinstance(pos, list) and len(pos) > 2 else "-"
        parts.append(f"{vid} {tm.get('flight_mode') or '-'} alt {alt} m "
                     f"batt {_fmt(tm.get('battery_pct'), '{:.0f}')}% caps {done}/{planned}")
    if v["sep_now"] is not None:
        parts.append(f"sep {v['sep_now']:.1f} m")
    return " | ".join(parts)


# ---- running it -----------------------------------------------------------------------------
def attach(client: Any, model: WatchModel) -> None:
    """Subscribe ``model`` to everything ``client`` (daemon.ground.client.DaemonClient) can see:
    subscriptions first, then liveliness (with history) and the status query (late joiner).
    Samples the client drops as foreign (not sent by the daemon) are counted in the model."""
    if hasattr(client, "on_foreign"):
        client.on_foreign(model.on_foreign)
    client.subscribe_events(model.on_event)
    client.subscribe_progress(model.on_progress)
    client.subscribe_telemetry(model.on_telemetry)
    client.watch_liveliness(model.on_liveliness)
    client.watch_status(model.on_status)


def run_watch(client: Any, model: WatchModel, *, live: bool = True,
              console: Console | None = None, stop: Callable[[WatchModel], bool] | None = None,
              refresh_hz: float = 4.0, duration_s: float | None = None,
              transient: bool = False, printer: PlainPrinter | None = None) -> None:
    """Show the view until ``stop(model)`` is true, ``duration_s`` passed, or Ctrl-C
    (KeyboardInterrupt propagates to the caller). ``client`` must be open and attached."""
    from rich.live import Live

    con = console or Console()
    period = 1.0 / refresh_hz
    t_end = None if duration_s is None else time.monotonic() + duration_s

    def tick() -> bool:
        if model.take_need_status():
            try:
                st = client.status(2.0)
            except Exception:  # a dying session: the next liveliness change tells
                log.debug("status query failed", exc_info=True)
                st = None
            if st is not None:
                model.on_status(st)
        if stop is not None and stop(model):
            return False
        return not (t_end is not None and time.monotonic() >= t_end)

    if live:
        with Live(render(model.copy()), console=con, refresh_per_second=refresh_hz,
                  transient=transient) as lv:
            while tick():
                lv.update(render(model.copy()))
                time.sleep(period)
            lv.update(render(model.copy()))
    else:
        printer = printer or PlainPrinter(con)
        while tick():
            printer.update(model.copy())
            time.sleep(period)
        printer.update(model.copy())
