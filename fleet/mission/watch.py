"""What FleetMission watches while it flies: the safety-monitor loop (samples from telemetry, the
plan's position now and its own separation ahead: ``MissionCore.samples`` / ``planned_now`` /
``planned_separation``), what it does with a monitor event, and the 10 Hz telemetry recorder
loop. Functions of the mission's state (``m``), run inside its TaskGroup."""

from __future__ import annotations

import logging
import time

import numpy as np

from fleet.mission import dropout, takeover
from fleet.mission.battery_return import _check_battery
from fleet.mission.core import MissionCore
from fleet.mission.report import _build_snapshot
from fleet.mission.state import FleetPhase
from fleet.mission.tracking_correction import update_corrections
from fleet.mission.vehicle_run import StreamMode
from fleet.safety.monitor import MonitorEvent

#: phases in which a monitor event's hold / pause is acted on
_ACTING = frozenset({FleetPhase.EXECUTING, FleetPhase.PAUSED, FleetPhase.RETURNING,
                     FleetPhase.TAKEOFF})


async def _monitor_loop(m: MissionCore) -> None:
    period = 1.0 / m.tol.monitor_rate_hz
    last_s: float | None = None
    while True:
        last_s = await m.off_beat.sleep(period, last_s)  # between the setpoint deadlines
        if m.deadman.check():
            m.stall.handle()
        m.fault("monitor")
        now = m.clock.now_s()
        for vid, r in m.runs.items():
            m.monitor.expect_offboard[vid] = r.stream is not None and r.offboard_ok
        # a vehicle whose link hears two autopilots: its samples are a mix of two aircraft
        # (fleet.mission.flight_watch: its column is kept out of the others' return instead)
        now_samples = {k: s for k, s in m.samples().items() if k not in m.duplicates}
        planned = m.planned_now()
        fence = {k: p for k, p in planned.items()
                 if m.runs[k].stream in (StreamMode.PLAN, StreamMode.RETURN)}
        events = m.monitor.check(m.mission_time_s, now_samples, fence, now,
                                 m.planned_separation())
        for vid, p in planned.items():
            s = now_samples.get(vid)
            if s is not None and m.runs[vid].stream == StreamMode.PLAN and m.clock.started:
                m.runs[vid].tracking.add(float(np.linalg.norm(s.pos_enu - p)))
        update_corrections(m)  # the setpoints' outer loop (fleet.mission.tracking_correction)
        for ev in events:
            await _act(m, ev)
        takeover.check(m)  # a vehicle left out of offboard too long (fleet.mission.takeover)
        if m.link_lost_since:
            dropout._tick(m)
        _check_battery(m)  # the live battery against the model (fleet.mission.battery_return)


async def _act(m: MissionCore, ev: MonitorEvent) -> None:
    """Record a monitor event; act on it (Hold every vehicle, or pause) while flying."""
    vid = ev.vehicles[0] if len(ev.vehicles) == 1 else None
    if dropout._on_monitor_event(m, ev):  # a dropped vehicle, or a dropout starts: no pause
        m.emit(ev.kind, ev.message, vid, logging.WARNING, vehicles=list(ev.vehicles),
               action="dropout", **ev.data)
        return
    lvl = logging.INFO if ev.action == "info" else logging.WARNING
    taken = ev.kind == "left_offboard" and vid is not None
    # the deadline after which nobody's action lands it (fleet.mission.takeover)
    extra = {"land_after_s": m.tol.takeover_land_after_s} if taken else {}
    m.emit(ev.kind, ev.message, vid, lvl, vehicles=list(ev.vehicles),
           action=ev.action, **ev.data, **extra)
    if taken and vid is not None:
        run = m.runs[vid]
        if m.vehicles[vid].in_air:
            takeover.started(m, vid)
        run.controllable = False  # never forced back to offboard
        run.stop_stream()
        v = m.vehicles[vid]
        if v.failsafe_active:  # the autopilot's failsafe, not an RC pilot: resumable
            run.failsafe_mode = v.flight_mode
            m.emit("failsafe_hold", f"{vid}: an autopilot failsafe took it out of offboard "
                   f"({v.flight_mode}); an operator resume may take it back after a fresh "
                   "preflight", vid, logging.WARNING, flight_mode=v.flight_mode)
    if m.phase not in _ACTING:
        return
    if ev.action == "hold":
        await m.hold_all(ev.message)
    elif ev.action == "pause":
        m.pause(ev.kind)


async def _telemetry_loop(m: MissionCore) -> None:
    """The 10 Hz telemetry records (one per vehicle) while a recorder is set."""
    period = 1.0 / m.tol.telemetry_rate_hz
    last_s: float | None = None
    while True:
        last_s = await m.off_beat.sleep(period, last_s)
        if m.recorder is None:
            continue
        snap = _build_snapshot(m).as_dict()
        t_unix = time.time()  # wall-clock stamp of the record (reports plot against it)
        for vid, vs in snap["vehicles"].items():
            m.recorder.telemetry({"vehicle_id": vid, "t_s": snap["mission_time_s"],
                                  "t_unix": round(t_unix, 3), "phase": snap["phase"], **vs})
