"""Fleet flight benchmark: three simulated vehicles, a long mission, the issue-4 targets.

    .venv/bin/python bench/bench_fleet.py [--minutes 10] [--rates 20,50] [--base-port 15300]
    PX4_BUILD_DIR=../shared/px4-sih .venv/bin/python bench/bench_fleet.py --px4 [--minutes 10]

With ``--px4`` every rate is flown twice, on the simulated fleet and on three real PX4 SITL (SIH)
instances (private instance numbers 30-32, API ports 14860+ unless ``--px4-instance-base`` /
``--px4-port-base`` say otherwise; booted fresh for the run), and the
figures are printed side by side. On PX4 the separation drift is commanded (uav1's setpoints
are offset towards uav2 at 3 m/s: PX4 has no drift injection) instead of injected in the
physics. ``--stalls N`` blocks the ground event loop for 200 ms N times while executing (a real
stall: MAVSDK re-sends the last setpoint) and reports how much the tracking error grows in the
2 s after each stall over the 2 s before it.

The simulated fleet runs in a child process (its physics must not share the ground side's GIL or
CPU account). For each setpoint rate a mission of ``--minutes`` of planned flight is flown
(three vehicles in parallel lanes 25 m apart, captures every ~8 s); near its end uav1 is made to
drift towards uav2 to measure the separation pause latency, then the fleet lands.

Figures printed (targets from issue 4):
- setpoint tick lateness p99 <= 5 ms, max <= 50 ms (all ticks of the run), printed beside the
  machine's floor: a bare timer at the same rate in another process, measured at the same time
  (bench/bench_timer.py; on a VM the host's preemption shows there);
- clock drift: mission time vs CLOCK_MONOTONIC since the clock start (0 by construction: the
  clock is a closed form of absolute time), and setpoint ticks vs the nominal count;
- tracking error RMS <= 1.0 m (telemetry vs planned position at the monitor rate);
- capture position error p95 <= 1.5 m;
- separation pause latency <= 200 ms (first telemetry sample under d_safe + margin, measured or
  predicted, seen by a 200 Hz observer -> the pause event);
- ground-side CPU <= 25 % of one core at 20 Hz (process CPU time / wall time while executing,
  MAVSDK's threads included);
- tick lateness p99 as ours / floor (goal <= 1.1): the bare timer wakes at the setpoint thread's
  own deadlines in its scheduling class during the flight (bench_timer.aligned_timer_child), the
  ticks are paired by deadline and the ratio is given per window of ``--window-s`` (median and
  spread over the windows), pooled, and as the per-tick excess (bench_timer.paired_ratios).
"""

from __future__ import annotations

import argparse
import asyncio
import faulthandler
import logging
import math
import multiprocessing as mp
import os
import resource
import signal
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bench_timer import aligned_timer_child, summary
from fleet_figures import loop_period_s, phase_growth, placebo_growth, report
from fleet_scenario import ORIGIN, DriftingGenerator, long_plan
from gil_probe import GilProbe  # bench/ is on sys.path: the script directory
from send_probe import SendProbe, ab_send_first

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fleet.link import FleetConfig, VehicleConfig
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


def _sim_child(launch: list[list[float]], base_port: int, conn: Any) -> None:
    logging.basicConfig(level=logging.ERROR)
    from fleet.sim import SimFleet, sim_specs_for
    with SimFleet(sim_specs_for(np.array(launch), ORIGIN), base_port=base_port) as sim:
        conn.send("ready")
        while True:
            msg = conn.recv()
            if msg[0] == "stop":
                break
            if msg[0] == "drift":
                sim.vehicle(msg[1]).drift(msg[2])
                conn.send("ok")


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
WINDOW_S = 20.0  # --window-s: the windows of the per-window ours / floor ratio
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


def _fleet(plan: Plan, base_port: int) -> FleetConfig:
    return FleetConfig(vehicles=[VehicleConfig(id=v.id, url=f"udpin://127.0.0.1:{base_port + i}",
                                               system_id=i + 1, has_camera=False)
                                 for i, v in enumerate(plan.vehicles)])


def _with_floor(rate: float, run: Any, sends: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run ``run(floor_grid)`` with the bare-timer floor measured in another process at the
    same moments: from ``floor_grid(deadline_s)`` on (the flight calls it once executing) it
    wakes at the setpoint thread's own deadlines, in its scheduling class, and after each
    wake-up sends ``sends`` (the vehicles) pre-built datagrams to a loopback sink
    (bench_timer.aligned_timer_child), until the flight has ended."""
    ctx = mp.get_context("spawn")
    floor_parent, floor_child = ctx.Pipe()
    tol = FlightTolerances().model_copy(update=TICK_OPTIONS)  # what the flight's thread gets
    sched = (tol.setpoint_sched_policy, tol.setpoint_sched_priority,
             tol.setpoint_sched_fallback_nice)
    floor = ctx.Process(target=aligned_timer_child, args=(rate, floor_child, sched, sends),
                        daemon=True)
    floor.start()
    try:
        r = run(lambda d: floor_parent.send(("grid", d)))
    finally:
        if floor.is_alive():
            floor_parent.send("stop")
    deadlines, late, sent_late = floor_parent.recv() if floor_parent.poll(10) else ([], [], [])
    floor.join(10)
    f: dict[str, Any] = dict(summary(late))
    f["series_s"] = (deadlines, late)
    f["sent_series_s"] = (deadlines, sent_late)  # after ``sends`` loopback datagrams
    f["sends"] = sends
    f["sent_p50_ms"] = summary(sent_late)["p50_ms"]
    f["sent_p99_ms"] = summary(sent_late)["p99_ms"]
    return r, f


def run_sim(plan: Plan, rate: float, port: int, minutes: float, stalls: int
            ) -> tuple[dict[str, Any], dict[str, float]]:
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    proc = ctx.Process(target=_sim_child, args=(
        [v.launch_enu.tolist() for v in plan.vehicles], port, child), daemon=True)
    proc.start()
    try:
        if not parent.poll(30) or parent.recv() != "ready":
            raise SystemExit("the simulated fleet did not start")
        fleet = FleetConfig(vehicles=[vc.model_copy(update={"has_camera": True})
                                      for vc in _fleet(plan, port).vehicles])
        return _with_floor(rate, lambda grid: asyncio.run(
            fly(plan, rate, fleet, parent, stalls, grid)), len(plan.vehicles))
    finally:
        parent.send(("stop",))
        proc.join(10)


PX4_INSTANCE_BASE = 30  # --px4-instance-base: PX4's instance numbers (lock files per number)
PX4_PORT_BASE = 14860  # --px4-port-base: the API ports (instance i: PX4_PORT_BASE + i)


def run_px4(plan: Plan, rate: float, minutes: float, stalls: int
            ) -> tuple[dict[str, Any], dict[str, float]]:
    import tempfile

    from px4_helpers import Px4Fleet, homes_for, px4_build_dir
    build = px4_build_dir()
    if build is None:
        raise SystemExit("--px4 needs PX4_BUILD_DIR (a PX4 SITL build, or ../shared/px4-sih)")
    with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
        px4 = Px4Fleet(build, Path(tmp), len(plan.vehicles), PX4_INSTANCE_BASE, PX4_PORT_BASE,
                       homes_for(plan))
        try:
            px4.start()
            return _with_floor(rate, lambda grid: asyncio.run(
                fly(plan, rate, px4.fleet(), None, stalls, grid)), len(plan.vehicles))
        finally:
            px4.stop()


def main() -> int:
    global BRIDGE_AFTER_TICKS, DEADMAN_PX4_S, DEADMAN_SIM_S, WINDOW_S, GIL_PROBE_LATE_S
    global SEND_PROBE, AB_SEND_FIRST
    global PX4_INSTANCE_BASE, PX4_PORT_BASE
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rates", default="20,50")
    ap.add_argument("--base-port", type=int, default=15300)
    ap.add_argument("--px4", action="store_true", help="also fly each rate on PX4 SITL (SIH)")
    ap.add_argument("--px4-instance-base", type=int, default=PX4_INSTANCE_BASE,
                    help="with --px4: the first PX4 instance number (sih_start.sh INSTANCE_BASE; "
                    "two runs at once need different ones)")
    ap.add_argument("--px4-port-base", type=int, default=PX4_PORT_BASE,
                    help="with --px4: the first API port (sih_start.sh API_PORT_BASE)")
    ap.add_argument("--stalls", type=int, default=0, help="200 ms ground stalls to inject")
    ap.add_argument("--no-sim", action="store_true", help="with --px4: PX4 only")
    ap.add_argument("--bridge-after-ticks", type=float, default=None,
                    help="FlightTolerances.stall_bridge_after_ticks (0: the dead-man's "
                    "short-stall setpoint bridge off, to compare)")
    ap.add_argument("--deadman-s", type=float, default=DEADMAN_PX4_S,
                    help="deadman_stall_s on PX4 (the simulated fleet keeps 0.5)")
    ap.add_argument("--dump", help="with --px4: write the PX4 run's figures and its tracking "
                    "error series (per vehicle, by mission time) to this JSON file")
    ap.add_argument("--sim-deadman-s", type=float, default=DEADMAN_SIM_S,
                    help="deadman_stall_s on the simulated fleet (raise it on a loaded machine)")
    ap.add_argument("--loop-ticks", action="store_true",
                    help="setpoints from event-loop ticks (FlightTolerances.setpoint_thread "
                    "off), to compare with the setpoint thread")
    ap.add_argument("--sched", choices=("normal", "fifo", "rr"), default=None,
                    help="FlightTolerances.setpoint_sched_policy (the floor gets the same)")
    ap.add_argument("--sched-priority", type=int, default=None,
                    help="FlightTolerances.setpoint_sched_priority (the floor gets the same)")
    ap.add_argument("--sched-others", choices=("on", "off"), default=None,
                    help="FlightTolerances.setpoint_sched_others")
    ap.add_argument("--capture-at-plan", choices=("on", "off"), default=None,
                    help="FlightTolerances.virtual_capture_at_planned_time")
    ap.add_argument("--gil-held", choices=("on", "off"), default=None,
                    help="FlightTolerances.setpoint_send_gil_held")
    ap.add_argument("--off-beat", choices=("on", "off"), default=None,
                    help="FlightTolerances.loop_off_beat")
    ap.add_argument("--gc-freeze", choices=("on", "off"), default=None,
                    help="FlightTolerances.setpoint_gc_freeze")
    ap.add_argument("--switch-interval", type=float, default=None,
                    help="FlightTolerances.gil_switch_interval_s (s; 0: leave CPython's)")
    ap.add_argument("--correction", choices=("on", "off"), default=None,
                    help="FlightTolerances.tracking_correction (the setpoints' slow outer loop)")
    ap.add_argument("--corr-gain", type=float, default=None,
                    help="FlightTolerances.tracking_correction_gain_per_s (1/s)")
    ap.add_argument("--corr-p", type=float, default=None,
                    help="FlightTolerances.tracking_correction_p")
    ap.add_argument("--corr-max", type=float, default=None,
                    help="FlightTolerances.tracking_correction_max_m (m)")
    ap.add_argument("--capture-window", type=float, default=None,
                    help="FlightTolerances.virtual_capture_window_s (s; closest approach)")
    ap.add_argument("--window-s", type=float, default=WINDOW_S,
                    help="window of the per-window ours / floor p99 ratio (s)")
    ap.add_argument("--gil-probe", type=float, default=None, metavar="MS",
                    help="diagnosis: which threads' frames go with wake-ups later than MS "
                    "(bench/gil_probe.py; the probe delays the sends, keep no figures)")
    ap.add_argument("--send-probe", action="store_true",
                    help="diagnosis: the setpoint round after the wake-up split into its "
                    "parts (bench/send_probe.py; delays the sends a little, keep no figures)")
    ap.add_argument("--ab-send-first", action="store_true",
                    help="A/B in one run: the ticks whose deadline index is odd skip the "
                    "setpoint thread's send_first (the round sends the prepared setpoints "
                    "after the tick's bookkeeping, as before it); split the dump by parity")
    args = ap.parse_args()
    SEND_PROBE = args.send_probe
    AB_SEND_FIRST = args.ab_send_first
    WINDOW_S = args.window_s
    PX4_INSTANCE_BASE, PX4_PORT_BASE = args.px4_instance_base, args.px4_port_base
    if args.gil_probe is not None:
        GIL_PROBE_LATE_S = args.gil_probe * 1e-3

    BRIDGE_AFTER_TICKS = args.bridge_after_ticks
    if args.loop_ticks:
        TICK_OPTIONS["setpoint_thread"] = False
    if args.sched is not None:
        TICK_OPTIONS["setpoint_sched_policy"] = args.sched
    if args.sched_priority is not None:
        TICK_OPTIONS["setpoint_sched_priority"] = args.sched_priority
    if args.sched_others is not None:
        TICK_OPTIONS["setpoint_sched_others"] = args.sched_others == "on"
    if args.capture_at_plan is not None:
        TICK_OPTIONS["virtual_capture_at_planned_time"] = args.capture_at_plan == "on"
    if args.gil_held is not None:
        TICK_OPTIONS["setpoint_send_gil_held"] = args.gil_held == "on"
    if args.off_beat is not None:
        TICK_OPTIONS["loop_off_beat"] = args.off_beat == "on"
    if args.gc_freeze is not None:
        TICK_OPTIONS["setpoint_gc_freeze"] = args.gc_freeze == "on"
    if args.switch_interval is not None:
        TICK_OPTIONS["gil_switch_interval_s"] = args.switch_interval or None
    if args.correction is not None:
        TICK_OPTIONS["tracking_correction"] = args.correction == "on"
    if args.corr_gain is not None:
        TICK_OPTIONS["tracking_correction_gain_per_s"] = args.corr_gain
    if args.corr_p is not None:
        TICK_OPTIONS["tracking_correction_p"] = args.corr_p
    if args.corr_max is not None:
        TICK_OPTIONS["tracking_correction_max_m"] = args.corr_max
    if args.capture_window is not None:
        TICK_OPTIONS["virtual_capture_window_s"] = args.capture_window
    DEADMAN_PX4_S = args.deadman_s
    DEADMAN_SIM_S = args.sim_deadman_s
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("fleet").setLevel(logging.ERROR)
    plan = long_plan(args.minutes)
    print(f"plan: {len(plan.vehicles)} vehicles, {plan.vehicles[0].trajectory.duration_s:.0f} s "
          f"of mission time, {sum(len(v.captures) for v in plan.vehicles)} captures")
    rows: list[tuple[str, dict[str, Any]]] = []
    for k, rate in enumerate(float(r) for r in args.rates.split(",")):
        if not (args.px4 and args.no_sim):
            r, f = run_sim(plan, rate, args.base_port + 10 * k, args.minutes, args.stalls)
            report("simulated fleet", r, f, WINDOW_S)
            rows.append((f"sim {rate:.0f} Hz", r))
        if args.px4:
            r, f = run_px4(plan, rate, args.minutes, args.stalls)
            report("PX4 SITL (SIH)", r, f, WINDOW_S)
            if args.dump:
                import json
                Path(args.dump).write_text(json.dumps(r | {"floor": f}, default=float))
            rows.append((f"PX4 {rate:.0f} Hz", r))
    if args.px4:
        print("\n| run | tracking RMS m | max m | capture p95 m | pause latency ms | CPU % |")
        print("|---|---|---|---|---|---|")
        for name, r in rows:
            print(f"| {name} | {r['tracking_rms_m']:.2f} | {r['tracking_max_m']:.2f} | "
                  f"{r['capture_p95_m']:.2f} | {r['pause_latency_ms']:.0f} | {r['cpu_pct']:.1f} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
