"""What FleetMission watches while it flies: samples from telemetry, the plan's position now, the
plan's own separation ahead, the safety-monitor loop (and what it does with an event) and the
10 Hz telemetry recorder loop. Functions of the mission (``m``), run inside its TaskGroup."""

from __future__ import annotations

import asyncio
import logging
import math
import time
from typing import TYPE_CHECKING

import numpy as np

from fleet.monitor import MonitorEvent, VehicleSample
from fleet.setpoints import Trajectory

if TYPE_CHECKING:
    from fleet.flight import FleetMission


def samples(m: FleetMission) -> dict[str, VehicleSample]:
    out: dict[str, VehicleSample] = {}
    for vid, v in m.vehicles.items():
        pv = v.pos_vel_enu()
        if pv is None:
            continue
        fresh = v.age_s("position_velocity_ned") < m.tol.heartbeat_timeout_s
        out[vid] = VehicleSample(vid, pv[0], pv[1], v.link_ok, v.gps_ok,
                                 v.battery_pct if math.isfinite(v.battery_pct) else 100.0,
                                 v.flight_mode, v.in_air, fresh)
    return out


def planned_now(m: FleetMission) -> dict[str, np.ndarray]:
    out: dict[str, np.ndarray] = {}
    st = m.clock.state()
    rst = m.return_clock.state() if m.return_clock else None
    for vid, mode in m.stream.items():
        if mode == "plan":
            out[vid] = m.generators[vid].trajectory.position(
                min(max(st.tau_s, 0.0), m.generators[vid].trajectory.duration_s))
        elif mode == "return" and rst is not None:
            out[vid] = m.return_paths[vid].position(rst.tau_s)
        elif mode == "rejoin" and m.rejoin_clock is not None:
            out[vid] = m.rejoin_paths[vid].position(m.rejoin_clock.state().tau_s)
        elif mode == "hover":
            out[vid] = m.hover_enu[vid]
    return out


def planned_separation(m: FleetMission, n: int = 9) -> dict[tuple[str, str], float]:
    """Per pair (sorted ids) of vehicles both on a planned path (plan or return legs), the
    plan's own minimum distance over the next ``prediction_horizon_s`` of path time."""
    paths: dict[str, tuple[Trajectory, float]] = {}
    st = m.clock.state()
    rst = m.return_clock.state() if m.return_clock else None
    for vid, mode in m.stream.items():
        if mode == "plan" and m.clock.started:
            paths[vid] = (m.generators[vid].trajectory, st.tau_s)
        elif mode == "return" and rst is not None:
            paths[vid] = (m.return_paths[vid], rst.tau_s)
    if len(paths) < 2:
        return {}
    ds = np.linspace(0.0, m.safety.prediction_horizon_s, n)
    pts: dict[str, np.ndarray] = {}
    for vid, (traj, tau) in paths.items():
        ts = np.clip(tau + ds, 0.0, traj.duration_s)
        pts[vid] = np.array([traj.position(float(t)) for t in ts])
    out: dict[tuple[str, str], float] = {}
    ids = sorted(pts)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            out[(a, b)] = float(np.min(np.linalg.norm(pts[a] - pts[b], axis=1)))
    return out


async def monitor_loop(m: FleetMission) -> None:
    period = 1.0 / m.tol.monitor_rate_hz
    while True:
        await asyncio.sleep(period)
        if m.deadman.check():
            m._stalled()
        if m.fault_hook is not None:
            m.fault_hook("monitor")
        now = m.clock.now_s()
        for vid in m.ids:
            m.monitor.expect_offboard[vid] = m.stream[vid] is not None \
                and vid in m.offboard_ok
        now_samples = samples(m)
        planned = planned_now(m)
        fence = {k: p for k, p in planned.items() if m.stream[k] in ("plan", "return")}
        events = m.monitor.check(m.mission_time_s, now_samples, fence, now,
                                 planned_separation(m))
        for vid, p in planned.items():
            s = now_samples.get(vid)
            if s is not None and m.stream[vid] == "plan" and m.clock.started:
                m.tracking[vid].add(float(np.linalg.norm(s.pos_enu - p)))
        for ev in events:
            await act(m, ev)
        from fleet.sorties import check_battery

        check_battery(m)  # the live battery against the energy model (fleet.sorties)


async def act(m: FleetMission, ev: MonitorEvent) -> None:
    vid = ev.vehicles[0] if len(ev.vehicles) == 1 else None
    lvl = logging.INFO if ev.action == "info" else logging.WARNING
    m.emit(ev.kind, ev.message, vid, lvl, vehicles=list(ev.vehicles),
              action=ev.action, **ev.data)
    if ev.kind == "left_offboard" and vid is not None:
        m.ctl_ok[vid] = False  # never forced back to offboard
        m.stop_stream(vid)
        v = m.vehicles[vid]
        if v.failsafe_active:  # the autopilot's failsafe, not an RC pilot: resumable
            m.failsafe_held[vid] = v.flight_mode
            m.emit("failsafe_hold", f"{vid}: an autopilot failsafe took it out of offboard "
                   f"({v.flight_mode}); an operator resume may take it back after a fresh "
                   "preflight", vid, logging.WARNING, flight_mode=v.flight_mode)
    if m.phase not in ("executing", "paused", "returning", "takeoff"):
        return
    if ev.action == "hold":
        await m._hold_all(ev.message)
    elif ev.action == "pause":
        m.pause(ev.kind)


async def telemetry_loop(m: FleetMission) -> None:
    period = 1.0 / m.tol.telemetry_rate_hz
    while True:
        await asyncio.sleep(period)
        if m.recorder is None:
            continue
        snap = m.snapshot()
        t_unix = time.time()  # wall-clock stamp of the record (reports plot against it)
        for vid, vs in snap["vehicles"].items():
            m.recorder.telemetry({"vehicle_id": vid, "t_s": snap["mission_time_s"],
                                     "t_unix": round(t_unix, 3), "phase": snap["phase"],
                                     **vs})


def on_stall(m: FleetMission) -> None:
    """The dead-man tripped (this loop or its thread saw the stall): stop mission time at
    the stall's start, stream nothing more, and stay paused until an operator resumes
    (the vehicles count as held by us, so ``resume()`` re-enters offboard). During the return
    legs (a safe end) no operator is waited for: ``return_stalled`` makes ``fly_return``
    continue them once the dead-man's Hold commands ran."""
    if m._stall_handled:
        return
    m._stall_handled = True
    start = m.deadman.trip_stall_start_s
    m.clock.freeze(start)
    if m.return_clock is not None:
        m.return_clock.freeze(start)
    for vid in m.ids:
        if m.stream[vid] is not None:
            m.held_by_us.add(vid)
        m.stop_stream(vid)
    if m.phase == "executing":
        m.set_phase("paused")
    gap = m.clock.now_s() - start if start is not None else float("nan")
    if m.phase == "returning":  # the safe end goes on by itself (fleet.flight_phases.fly_return)
        m.return_stalled = True
        m.emit("deadman_stall", f"ground process stalled for {gap:.2f} s during the return "
               "legs: every vehicle commanded to Hold; the return legs continue",
               level=logging.WARNING, stall_s=gap)
        return
    m.emit("deadman_stall", f"ground process stalled for {gap:.2f} s: mission paused, "
           "every vehicle commanded to Hold; resume to continue", level=logging.WARNING,
           stall_s=gap)
