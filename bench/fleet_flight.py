"""One flight of bench_fleet.py: ``fly`` connects, preflights and flies a ``FleetMission``,
injects the ground stalls and the separation drift, and returns the run's figures (its options:
the module constants below, which bench_fleet.main sets from the command line)."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import os
import resource
import time
from pathlib import Path
from typing import Any

import numpy as np
from fleet_figures import loop_period_s, phase_growth, placebo_growth  # bench/ is on sys.path
from fleet_scenario import DriftingGenerator
from gil_probe import GilProbe
from send_probe import SendProbe, ab_send_first, ab_send_whole

from fleet.link import FleetConfig
from fleet.mission import FleetMission
from fleet.params import FlightTolerances
from fleet.safety import pairwise_separation
from planner.io import Plan
from planner.params import SafetyParams

PX4_LEAD_S = 0.06
DRIFT_WAIT_S = 60.0  # the commanded drift must bring the separation warning within this
#: PX4: the tracking correction and closest-approach captures of deploy/px4-sitl.yaml (the
#: --correction / --corr-* / --capture-window flags override them)
PX4_OUTER_KEYS = ("tracking_correction", "tracking_correction_gain_per_s",
                  "tracking_correction_p", "tracking_correction_max_m",
                  "virtual_capture_window_s")


def _px4_outer() -> dict[str, Any]:
    import yaml
    flight = yaml.safe_load((Path(__file__).resolve().parents[1] / "deploy" /
                             "px4-sitl.yaml").read_text())["flight"]
    return {k: flight[k] for k in PX4_OUTER_KEYS if k in flight}


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _p95(xs: list[Any]) -> float:
    v = [float(x) for x in xs if x is not None]
    return float(np.percentile(v, 95)) if v else math.nan


BRIDGE_AFTER_TICKS: float | None = None  # --bridge-after-ticks (None: the default)
DEADMAN_PX4_S = 2.0  # --deadman-s: FlightTolerances.deadman_stall_s on PX4
DEADMAN_SIM_S = 0.5  # --sim-deadman-s: the same on the simulated fleet
GIL_PROBE_LATE_S: float | None = None  # --gil-probe (ms -> s): bench/gil_probe.py
SEND_PROBE = False  # --send-probe: bench/send_probe.py
AB_SEND_FIRST = False  # --ab-send-first: every other tick without send_first (A/B in one run)
AB_SEND_WHOLE = False  # --ab-send-whole: every other tick without send_whole (A/B in one run)
TICK_OPTIONS: dict[str, Any] = {}  # --loop-ticks / --switch-interval (FlightTolerances keys)


async def fly(plan: Plan, rate_hz: float, fleet: FleetConfig, conn: Any | None,
              stalls: int = 0, floor_grid: Any = None) -> dict[str, Any]:
    """``conn``: the simulated fleet's pipe (drift injected in its physics); None: PX4.
    ``floor_grid(deadline_s)``: called once executing with a deadline of the setpoint thread
    (the floor timer then ticks at the same deadlines, bench_timer.aligned_timer_child)."""
    # PX4: the setpoint lead of deploy/px4-sitl.yaml (PX4's own response lag)
    # PX4: the dead-man at DEADMAN_PX4_S: on this shared 2-core machine (load 20-33) loop
    # stalls of 1.3 s happened, and the dead-man's Hold ends the run (it is not measured here)
    tol = FlightTolerances(setpoint_rate_hz=rate_hz, health_timeout_s=60.0,
                           setpoint_lead_s=0.0 if conn is not None else PX4_LEAD_S,
                           deadman_stall_s=DEADMAN_SIM_S if conn is not None else DEADMAN_PX4_S)
    if BRIDGE_AFTER_TICKS is not None:
        tol = tol.model_copy(update={"stall_bridge_after_ticks": BRIDGE_AFTER_TICKS})
    if conn is None:
        tol = tol.model_copy(update=_px4_outer())
    tol = tol.model_copy(update=TICK_OPTIONS)
    safety = SafetyParams()
    m = FleetMission(plan, fleet, tol, safety)
    probe = GilProbe(GIL_PROBE_LATE_S) if GIL_PROBE_LATE_S is not None else None
    if probe is not None:  # run() hands this bound attribute to the setpoint thread
        m._thread_round = probe.wrap(m._thread_round)  # type: ignore[method-assign]
    if AB_SEND_FIRST:
        ab_send_first(m, rate_hz)
    if AB_SEND_WHOLE:
        ab_send_whole(rate_hz)
    send_probe = SendProbe() if SEND_PROBE else None
    if send_probe is not None:
        send_probe.install(m)
    await m.connect()
    await m.preflight()
    task = asyncio.create_task(m.run())
    while m.phase != "executing":
        if task.done():
            await task
        await asyncio.sleep(0.05)
    if floor_grid is not None:
        while not m.clock.stats.deadline_samples_s:
            await asyncio.sleep(0.01)
        floor_grid(m.clock.stats.deadline_samples_s[-1])
    cpu0, wall0 = _cpu_s(), time.monotonic()
    sent0 = sum(v.setpoints_sent for v in m.vehicles.values())
    drift_at = m.duration_s - 25.0
    last_print = time.monotonic()
    errs: list[tuple[float, float]] = []  # (monotonic, max tracking error over the vehicles)
    errs_tau: list[tuple[float, dict[str, float]]] = []  # (mission time, error per vehicle)
    stall_at = [drift_at * (k + 1) / (stalls + 1) for k in range(stalls)]
    stall_t: list[float] = []
    stall_tau: list[float] = []

    corr_seen: list[Any] = []  # the tracking corrections' offsets (m), sampled
    corr_series: list[Any] = []  # (mission time, vehicle, offset ENU, planned velocity ENU)

    async def sample_errors() -> None:
        last_s: float | None = None
        while True:  # the bench's own sampler between the setpoint deadlines, as the monitor
            last_s = await m.off_beat.sleep(0.05, last_s)
            if m.phase == "executing":
                tau = m.mission_time_s
                for vid, g in m.generators.items():
                    if g.correction is not None:
                        corr_seen.append(g.correction.offset_enu)
                        corr_series.append((tau, vid, g.correction.offset_enu.tolist(),
                                            g.trajectory.derivative(tau, 1).tolist()))
            s, pl = m.samples(), m.planned_now()
            e = [float(np.linalg.norm(s[v].pos_enu - pl[v])) for v in pl if v in s]
            if e and m.phase == "executing":
                errs.append((time.monotonic(), max(e)))
                errs_tau.append((m.mission_time_s, {
                    v: float(np.linalg.norm(s[v].pos_enu - pl[v])) for v in pl if v in s}))

    sampler = asyncio.create_task(sample_errors())
    while m.mission_time_s < drift_at and not task.done():
        await asyncio.sleep(0.2)
        if stall_at and m.mission_time_s >= stall_at[0]:
            stall_at.pop(0)
            stall_t.append(time.monotonic())
            stall_tau.append(m.mission_time_s)
            time.sleep(0.2)  # the injected 200 ms ground stall (blocks the loop)
        if time.monotonic() - last_print > 15.0:
            last_print = time.monotonic()
            kinds = [e.kind for e in m.events if e.kind not in ("status_text", "flight_mode")]
            print(f"  [{rate_hz:.0f} Hz] phase {m.phase} t={m.mission_time_s:.0f}/"
                  f"{m.duration_s:.0f} s; last events: {kinds[-3:]}", flush=True)
        if m.phase == "paused":
            last = [f"{e.kind}: {e.message}" for e in m.events
                    if e.kind not in ("status_text", "flight_mode")][-4:]
            raise SystemExit(f"the mission paused: {m.monitor.blocking_reasons()}; {last}")
    cpu, wall = _cpu_s() - cpu0, time.monotonic() - wall0
    sampler.cancel()

    def window_max(t0: float, t1: float) -> float:
        return max((e for t, e in errs if t0 <= t < t1), default=math.nan)

    stall_growth = [window_max(t, t + 2.0) - window_max(t - 2.0, t) for t in stall_t]
    sent = sum(v.setpoints_sent for v in m.vehicles.values()) - sent0
    st = m.clock.state()
    assert m.clock.start_s is not None
    drift_s = st.tau_s - (st.t_s - m.clock.start_s)
    taken_before = m.captures.taken
    tracking = {vid: (t.rms_m, t.max_m) for vid, t in m.tracking.items()}  # before the drift
    # separation pause latency
    seen: list[float] = []
    warn = safety.d_safe_m + safety.separation_margin_m

    async def observe() -> None:
        while not seen:
            s = m.samples()
            if {"uav1", "uav2"} <= set(s):
                pos = np.array([s["uav1"].pos_enu, s["uav2"].pos_enu])
                vel = np.array([s["uav1"].vel_enu, s["uav2"].vel_enu])
                d, dp, _ = pairwise_separation(pos, vel, safety.prediction_horizon_s)
                if min(d[0, 1], dp[0, 1]) < warn:
                    seen.append(time.monotonic())
            await asyncio.sleep(0.005)

    obs = asyncio.create_task(observe())
    drifter: DriftingGenerator | None = None
    if conn is not None:
        conn.send(("drift", "uav1", (0.0, 3.0, 0.0)))
        await asyncio.to_thread(conn.recv)
    else:
        drifter = DriftingGenerator(m.generators["uav1"])
        p1, p2 = m.samples()["uav1"].pos_enu, m.samples()["uav2"].pos_enu
        d = (p2 - p1) * np.array([1.0, 1.0, 0.0])
        drifter.vel_enu = 3.0 * d / float(np.linalg.norm(d))
        drifter.t0 = m.clock.now_s()
        m.generators["uav1"] = drifter
    drift_t0 = time.monotonic()
    while not any(e.kind == "separation_warning" for e in m.events):
        await asyncio.sleep(0.01)
        if time.monotonic() - drift_t0 > DRIFT_WAIT_S or task.done():
            last = [f"{e.kind}: {e.message}" for e in m.events
                    if e.kind not in ("status_text", "flight_mode")][-6:]
            raise SystemExit(f"no separation warning {DRIFT_WAIT_S:.0f} s into the drift "
                             f"(phase {m.phase}); last events: {last}")
    await asyncio.wait_for(obs, 2.0)
    ev = next(e for e in m.events if e.kind == "separation_warning")
    latency = ev.data["mono_s"] - seen[0]
    if conn is not None:
        conn.send(("drift", "uav1", (0.0, 0.0, 0.0)))
        await asyncio.to_thread(conn.recv)
    await m.land()
    res = await task
    await m.close()
    # after the flight: the placebo is seconds of CPU on the event loop (a dead-man stall)
    stall_growth_phase = phase_growth(errs_tau, stall_tau, loop_period_s(plan))
    stall_placebo = placebo_growth(errs_tau, stall_tau, loop_period_s(plan)) if stalls else []
    stats = m.clock.stats
    loop_stats = m.loop_clock.stats  # the event loop's own ticks (with the setpoint thread)
    return {
        "setpoint_thread": m.tol.setpoint_thread,
        "switch_interval_s": m.tol.gil_switch_interval_s,
        "loop_tick_p99_ms": loop_stats.percentile_s(99) * 1e3,
        "loop_tick_max_ms": loop_stats.max_lateness_s * 1e3, "loop_ticks": loop_stats.ticks,
        "rate_hz": rate_hz, "mission_s": wall,
        "tick_p99_ms": stats.percentile_s(99) * 1e3, "tick_max_ms": stats.max_lateness_s * 1e3,
        "late_ticks": stats.late, "skipped_ticks": stats.skipped, "ticks": stats.ticks,
        "clock_drift_s": drift_s,
        "setpoints_per_vehicle_vs_nominal": sent / len(m.vehicles) / (wall * rate_hz),
        "tracking_rms_m": math.sqrt(float(np.mean([r * r for r, _ in tracking.values()]))),
        "tracking_max_m": max(mx for _, mx in tracking.values()),
        "work_p99_ms": stats.percentile_s(99, work=True) * 1e3,
        "work_p50_ms": stats.percentile_s(50, work=True) * 1e3,
        "sent_p99_ms": stats.percentile_s(99, sent=True) * 1e3,
        "sent_p50_ms": stats.percentile_s(50, sent=True) * 1e3,
        "tick_p50_ms": stats.percentile_s(50) * 1e3,
        "sent_max_ms": stats.max_sent_lateness_s * 1e3, "sent_ticks": len(stats.sent_samples_s),
        "sent_prepared": m.prepared.sent_prepared if m.prepared else 0,
        "sent_live": m.prepared.sent_live if m.prepared else 0,
        "work_max_ms": stats.max_work_s * 1e3,
        "load_avg": os.getloadavg()[0],
        "capture_p95_m": res.capture_error_p95_m, "captures": taken_before,
        "capture_p95_at_plan_m": _p95([row.get("planned_time_error_m")
                                       for row in m.captures.manifest]),
        "correction_max_m": max((float(np.linalg.norm(c)) for c in corr_seen), default=0.0),
        "correction_series": corr_series,
        "correction_rms_m": math.sqrt(float(np.mean([float(c @ c) for c in corr_seen])))
        if corr_seen else 0.0,
        "pause_latency_ms": latency * 1e3, "cpu_pct": 100.0 * cpu / wall,
        "landed": all(res.landed.values()),
        "stall_growth_m": stall_growth,
        "stall_growth_phase_m": stall_growth_phase, "stall_placebo_m": stall_placebo,
        "link_lost_events": sum(1 for e in m.events if e.kind == "link_lost"),
        "duplicate_events": sum(1 for e in m.events if e.kind == "duplicate_autopilot"),
        "watch_margin": {vid: dataclasses.asdict(w) for vid, w in m.watch_margin.items()},
        "bridged_rounds": m.deadman.bridged,
        "errors_by_mission_time": errs_tau, "stall_mission_times_s": stall_tau,
        "loop_period_s": loop_period_s(plan),
        "priority": stream_priority(m),
        "capture_rows": [{k: row.get(k) for k in CAPTURE_DIAG} for row in m.captures.manifest],
        "clock_start_s": m.clock.start_s,
        "gil_probe": (probe.table() if probe is not None else [])
        + (send_probe.table(wall0) if send_probe is not None else []),
        "wake_series_s": (list(stats.deadline_samples_s), list(stats.samples_s)),
        "sent_series_s": (list(stats.sent_deadline_samples_s), list(stats.sent_samples_s)),
    }


CAPTURE_DIAG = ("vehicle", "mission_time_s", "planned_time_s", "planned_e_m", "planned_n_m",
                "planned_u_m", "actual_e_m", "actual_n_m", "actual_u_m", "position_error_m",
                "sample_age_s", "read_s", "actual_vel_enu", "planned_time_error_m")


def stream_priority(m: FleetMission) -> str | None:
    """What the setpoint thread got (fleet.stream.thread_priority), if it ran."""
    return m.stream_priority


