"""The single-autopilot guard in flight: a second autopilot with a vehicle's system id that starts
talking after the preflight (a second aircraft powered on later with the same MAV_SYS_ID) gets
our commands and setpoints too, and mixes its telemetry into that vehicle's.

What is watched (``watch_in_flight``, one task of FleetMission.run's TaskGroup, from the start
of the run, right after the preflight, to the landing; the recordings are released in its
``finally``): every vehicle's link records its GLOBAL_POSITION_INT reports (boot time and
position, fleet.link.report_watch; ATTITUDE, which the preflight also watches, is not: at PX4's
100 Hz its callbacks cost ~8 % of a core in flight) and its heartbeats, and every
``single_autopilot_flight_check_s`` the rule of fleet.safety.single_autopilot is read over the
reports that arrived in the last ``single_autopilot_flight_window_s`` (the same thresholds as the
preflight's: at least ``single_autopilot_min_steps`` and ``single_autopilot_min_fraction`` of
the steps impossible, or too many heartbeats). The rule's time base is the autopilot's boot
clock: a link-loss gap or a ground stall is one long step with a correspondingly long allowed
jump, not an impossible one.

The action when it fires (``on_duplicate``; docs/design-choices.md, "In flight"):

- that vehicle is told to Land at once: a Land to its system id reaches both autopilots, so both
  land where they are, without setpoints and without a position of ours. It leaves mission
  control (``controllable`` False, no setpoints, no captures, never held: ``MissionCore.hold_all``
  skips it), the monitor ignores its samples (a mix of two aircraft: neither separation nor
  fence can trust them), and it counts as down only once neither autopilot reported armed or
  in the air for ``single_autopilot_down_quiet_s`` (``MissionCore.twins_down``);
- its keep-out is the column below the position our setpoints held it to (the plan's position
  now; its own telemetry is the mix), as a dropped vehicle's (``MissionCore.keepout_at``);
- the others: while the plan flies (or is paused, or before the mission clock: take-off,
  offboard entry, hover), they are held where they are (PX4 Hold, braking on the spot) and the
  mission ends with the planned return: each climbs vertically to its own transit altitude, all
  above the column's top, flies level to above its launch point and lands (ends ABORTED).
  During the return legs they go on; while landing everyone lands.
  Why not pause and fly on: the plan's separation from that vehicle assumed it follows its
  plan; it now descends through altitudes the plan gave to others, and no monitor can see it.
  Why not land the others in place: a vehicle below it would land under it; the return's level
  legs pass above its column. Left: a vehicle holding inside the column below it (the plan's
  3-D separation allows one a few metres under another) climbs through it; the event names any
  such vehicle (``in_column``).
- event ``duplicate_autopilot`` (WARNING: the evidence, the keep-out, what the others do) and
  the snapshot's ``duplicate_autopilot`` (the daemon's status).
"""

from __future__ import annotations

import dataclasses
import logging
import math

import numpy as np

from fleet.errors import AutopilotEvidence
from fleet.link.report_watch import POSITION_STREAM
from fleet.mission.core import MissionCore
from fleet.mission.state import FleetPhase
from fleet.safety.single_autopilot import (
    WatchMargin,
    impossible_steps,
    last_clean_report,
    read_watch,
    report_positions_m,
    start_watch,
    stop_watches,
)
from planner.frames import geodetic_to_enu
from planner.search import Keepout

log = logging.getLogger(__name__)
P = FleetPhase
#: the others are held, then fly the planned return (the mission ends ABORTED)
_RETURN_PHASES = frozenset({P.PREFLIGHT, P.TAKEOFF, P.EXECUTING, P.PAUSED})
_NO_HOLD = frozenset({P.PREFLIGHT, P.TAKEOFF})  # Hold refused there (commands.TAKEOFF_REFUSAL)
WATCHED = (POSITION_STREAM,)


def watch_enabled(m: MissionCore) -> bool:
    return m.tol.single_autopilot_guard and m.tol.single_autopilot_in_flight


async def watch_in_flight(m: MissionCore) -> None:
    """Record every vehicle's GLOBAL_POSITION_INT and read the rule until cancelled (the end of
    the run); see the module docstring."""
    tol = m.tol
    if not watch_enabled(m):
        if tol.single_autopilot_guard:
            log.warning("single-autopilot guard off in flight (single_autopilot_in_flight): a "
                        "second autopilot that starts talking after the preflight is not seen")
        return
    try:
        for v in m.vehicles.values():
            v.stop_report_watch()  # the preflight's (ATTITUDE too), if still on
            start_watch(v, WATCHED)
        last_s: float | None = None
        while True:
            last_s = await m.off_beat.sleep(tol.single_autopilot_flight_check_s, last_s)
            check_links(m)
    finally:
        stop_watches(m.vehicles)


def check_links(m: MissionCore) -> dict[str, AutopilotEvidence]:
    """One reading of every watched link not flagged yet; acts on each vehicle flagged."""
    found: dict[str, AutopilotEvidence] = {}
    for vid, v in m.vehicles.items():
        watch = v.telemetry.report_watch
        if vid in m.duplicates or not watch.active:
            continue
        ev, flagged = read_watch(watch, v.telemetry.system_id, v.now_s(), m.tol,
                                 m.tol.single_autopilot_flight_window_s)
        m.watch_margin.setdefault(vid, WatchMargin()).add(ev, m.tol)
        if flagged:
            found[vid] = ev
    for vid, ev in sorted(found.items()):
        on_duplicate(m, vid, ev)
    return found


def _held_position(m: MissionCore, vid: str) -> tuple[np.ndarray | None, str]:
    """Where ``vid`` is, as far as anything but its mixed telemetry tells (plan ENU), and what
    that is: the position its setpoints hold it to while it streams; else (its stream already
    stopped, e.g. the twin's heartbeats read as leaving offboard: PX4 then holds it) its last
    GLOBAL_POSITION_INT before the first impossible step of the window; else its telemetry."""
    planned = m.planned_now().get(vid)
    if planned is not None:
        return np.asarray(planned, dtype=np.float64), "its setpoints' position"
    v = m.vehicles[vid]
    watch = v.telemetry.report_watch
    clean = last_clean_report(
        watch.reports_since(POSITION_STREAM, v.now_s() - m.tol.single_autopilot_flight_window_s),
        m.tol)
    if clean is not None and clean.lla is not None:
        return geodetic_to_enu(np.array(clean.lla, dtype=np.float64), m.plan.origin), \
            "its last report before the second autopilot's"
    pv = v.pos_vel_enu()
    return (None, "none") if pv is None else (np.asarray(pv[0]), "its telemetry (a mix)")


def _in_column(m: MissionCore, vid: str, ko: Keepout) -> list[str]:
    """The other vehicles in the air inside ``ko``'s planned-separation radius, below its top."""
    out = []
    for other, v in m.vehicles.items():
        if other == vid or other in m.duplicates or not v.in_air:
            continue
        pv = v.pos_vel_enu()
        if pv is None:
            continue
        p = np.asarray(pv[0], dtype=np.float64)
        if float(np.linalg.norm(p[:2] - ko.xy)) < m.safety.planned_separation_m \
                and p[2] < ko.z_high_m:
            out.append(other)
    return out


def on_duplicate(m: MissionCore, vid: str, ev: AutopilotEvidence) -> None:
    """``vid``'s link hears two autopilots: land it, take it out of the mission, and end the
    mission for the others (module docstring)."""
    pos, source = _held_position(m, vid)
    m.flag_duplicate(vid, ev)
    m.runs[vid].held_by_us = False
    m.vehicles[vid].stop_report_watch()  # named: its recording (kept) costs callbacks only
    m.monitor.ignored.add(vid)
    m.monitor.active = {(k, vs) for k, vs in m.monitor.active if vid not in vs}
    ko = None
    if pos is not None:
        ko = m.keepout_at(pos)
        m.keepouts.append(ko)
    phase = m.phase
    others = [o for o in m.ids if o not in m.duplicates]
    if phase in _RETURN_PHASES and others:
        action = "the others hold, then fly the planned return above its column"
    elif phase is P.RETURNING:
        action = "the others fly their return legs on"
    else:
        action = "the others land"
    inside = [] if ko is None else _in_column(m, vid, ko)
    m.emit("duplicate_autopilot", f"{ev.describe()}: landing it (a Land to this system id lands "
           f"both where they are); it leaves mission control; {action}"
           + (f"; inside its column: {', '.join(inside)}" if inside else ""), vid,
           logging.WARNING, evidence=dataclasses.asdict(ev), landing=True, in_flight=True,
           phase=str(phase), others=action, in_column=inside, keepout_from=source,
           keepout=None if ko is None else {
               "xy": [round(float(x), 2) for x in ko.xy], "z_low_m": round(ko.z_low_m, 2),
               "z_high_m": round(ko.z_high_m, 2)})
    m.spawn(_land_and_end(m, vid, phase in _RETURN_PHASES and bool(others),
                          phase not in _NO_HOLD))


async def _land_and_end(m: MissionCore, vid: str, end_mission: bool, hold: bool) -> None:
    try:
        await m.vehicles[vid].land()
    except Exception as err:  # the landing of the rest (_land_all) asks again
        m.emit("land_failed", f"Land for the two autopilots refused: {err}", vid,
               logging.ERROR)
    if not end_mission or m.phase not in _RETURN_PHASES:
        return
    if hold:
        await m.hold_all(f"{vid}: two autopilots on its link")
    m.requests.post("abort")


def twins_down(m: MissionCore, vid: str, now_s: float) -> bool:
    """False while a flagged vehicle's link reported armed or in the air within
    ``single_autopilot_down_quiet_s`` (True for any other vehicle)."""
    last = m.twin_airborne_s.get(vid, -math.inf)
    return vid not in m.duplicates or now_s - last >= m.tol.single_autopilot_down_quiet_s


def recorded_steps(m: MissionCore) -> dict[str, tuple[int, int, int]]:
    """Per vehicle, over what its link recorded of GLOBAL_POSITION_INT (in flight: the whole
    flight so far): (reports, boot time going back, jumps), the rule's counts without its
    window; the false-alarm margin that tests and benches report."""
    out = {}
    for vid, v in m.vehicles.items():
        reps = v.telemetry.report_watch.reports(POSITION_STREAM)
        back, jumps, _ = impossible_steps(np.array([r.boot_s for r in reps]),
                                          report_positions_m(reps), m.tol)
        out[vid] = (len(reps), back, jumps)
    return out
