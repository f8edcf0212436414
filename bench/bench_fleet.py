"""Fleet flight benchmark: three simulated vehicles, a long mission, the issue-4 targets.

    .venv/bin/python bench/bench_fleet.py [--minutes 10] [--rates 20,50] [--base-port 15300]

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
  MAVSDK's threads included).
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

from bench_timer import summary, timer_child  # bench/ is on sys.path: the script directory

from fleet.config import FleetConfig, VehicleConfig
from fleet.flight import FleetMission
from fleet.monitor import pairwise_separation
from planner.params import FlightTolerances, GeoOrigin, SafetyParams, VehicleLimits
from planner.planfile import Capture, Plan, VehiclePlan
from planner.trajectory import min_jerk_through

ORIGIN = GeoOrigin()
LANE_M = 25.0


def long_plan(minutes: float, n: int = 3) -> Plan:
    """n vehicles flying lanes (10 m x 40 m loops) for about ``minutes`` of mission time."""
    lim = VehicleLimits(v_xy_mps=4.0, a_max_mps2=1.5)
    target = minutes * 60.0
    vehicles = []
    for i in range(n):
        launch = np.array([i * LANE_M, -5.0, 0.0])
        start = launch + np.array([0.0, 0.0, 5.0 + 2.0 * i])
        loop = np.array([[0, 40, 0], [10, 40, 0], [10, 0, 0], [0, 0, 0]], dtype=float)
        k = 1
        while True:  # interior knots are flown through: add loops until long enough
            wps = np.vstack([start] + [start + loop] * k)
            traj = min_jerk_through(wps, None, limits=lim)
            if traj.duration_s >= target:
                break
            k = max(k + 1, math.ceil(k * target / traj.duration_s))
        caps = [Capture(float(t), traj.position(t), float(traj.yaw(t)), -0.6)
                for t in np.arange(4.0, traj.duration_s - 4.0, 8.0)]
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch, traj, caps))
    return Plan(origin=ORIGIN, scene_path=None, scene_sha256="0" * 64, params={},
                vehicles=vehicles, metrics={}, scene_name="bench")


def _sim_child(launch: list[list[float]], base_port: int, conn: Any) -> None:
    logging.basicConfig(level=logging.ERROR)
    from fleet.sim.fleet import SimFleet, sim_specs_for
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


async def fly(plan: Plan, rate_hz: float, base_port: int, conn: Any) -> dict[str, Any]:
    fleet = FleetConfig(vehicles=[VehicleConfig(id=v.id, url=f"udpin://127.0.0.1:{base_port + i}",
                                                system_id=i + 1)
                                  for i, v in enumerate(plan.vehicles)])
    tol = FlightTolerances(setpoint_rate_hz=rate_hz)
    safety = SafetyParams()
    m = FleetMission(plan, fleet, tol, safety)
    await m.connect()
    await m.preflight()
    task = asyncio.create_task(m.run())
    while m.phase != "executing":
        if task.done():
            await task
        await asyncio.sleep(0.05)
    cpu0, wall0 = _cpu_s(), time.monotonic()
    sent0 = sum(v.setpoints_sent for v in m.vehicles.values())
    drift_at = m.duration_s - 25.0
    last_print = time.monotonic()
    while m.mission_time_s < drift_at and not task.done():
        await asyncio.sleep(0.2)
        if time.monotonic() - last_print > 15.0:
            last_print = time.monotonic()
            kinds = [e.kind for e in m.events if e.kind not in ("status_text", "flight_mode")]
            print(f"  [{rate_hz:.0f} Hz] phase {m.phase} t={m.mission_time_s:.0f}/"
                  f"{m.duration_s:.0f} s; last events: {kinds[-3:]}", flush=True)
        if m.phase == "paused":
            raise SystemExit(f"the mission paused: {m.monitor.blocking_reasons()}")
    cpu, wall = _cpu_s() - cpu0, time.monotonic() - wall0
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
    conn.send(("drift", "uav1", (0.0, 3.0, 0.0)))
    await asyncio.to_thread(conn.recv)
    while not any(e.kind == "separation_warning" for e in m.events):
        await asyncio.sleep(0.01)
    await asyncio.wait_for(obs, 2.0)
    ev = next(e for e in m.events if e.kind == "separation_warning")
    latency = ev.data["mono_s"] - seen[0]
    conn.send(("drift", "uav1", (0.0, 0.0, 0.0)))
    await asyncio.to_thread(conn.recv)
    await m.land()
    res = await task
    await m.close()
    stats = m.clock.stats
    return {
        "rate_hz": rate_hz, "mission_s": wall,
        "tick_p99_ms": stats.percentile_s(99) * 1e3, "tick_max_ms": stats.max_lateness_s * 1e3,
        "late_ticks": stats.late, "skipped_ticks": stats.skipped, "ticks": stats.ticks,
        "clock_drift_s": drift_s,
        "setpoints_per_vehicle_vs_nominal": sent / len(m.vehicles) / (wall * rate_hz),
        "tracking_rms_m": math.sqrt(float(np.mean([r * r for r, _ in tracking.values()]))),
        "tracking_max_m": max(mx for _, mx in tracking.values()),
        "work_p99_ms": stats.percentile_s(99, work=True) * 1e3,
        "work_max_ms": stats.max_work_s * 1e3,
        "load_avg": os.getloadavg()[0],
        "capture_p95_m": res.capture_error_p95_m, "captures": taken_before,
        "pause_latency_ms": latency * 1e3, "cpu_pct": 100.0 * cpu / wall,
        "landed": all(res.landed.values()),
    }


def main() -> int:
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--rates", default="20,50")
    ap.add_argument("--base-port", type=int, default=15300)
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("fleet").setLevel(logging.ERROR)
    plan = long_plan(args.minutes)
    print(f"plan: {len(plan.vehicles)} vehicles, {plan.vehicles[0].trajectory.duration_s:.0f} s "
          f"of mission time, {sum(len(v.captures) for v in plan.vehicles)} captures")
    ctx = mp.get_context("spawn")
    rows = []
    for k, rate in enumerate(float(r) for r in args.rates.split(",")):
        parent, child = ctx.Pipe()
        port = args.base_port + 10 * k
        proc = ctx.Process(target=_sim_child, args=(
            [v.launch_enu.tolist() for v in plan.vehicles], port, child), daemon=True)
        proc.start()
        floor_parent, floor_child = ctx.Pipe()
        floor = ctx.Process(target=timer_child, args=(rate, 4.0 * args.minutes * 60.0 + 600.0,
                                                      floor_child), daemon=True)
        try:
            if not parent.poll(30) or parent.recv() != "ready":
                raise SystemExit("the simulated fleet did not start")
            floor.start()
            rows.append(asyncio.run(fly(plan, rate, port, parent)))
        finally:
            parent.send(("stop",))
            proc.join(10)
            if floor.is_alive():
                floor_parent.send("stop")
        f = summary(floor_parent.recv() if floor_parent.poll(10) else [])
        floor.join(10)
        r = rows[-1]
        print(f"\n== {rate:.0f} Hz, {r['mission_s']:.0f} s executing ==")
        print(f"tick lateness p99 {r['tick_p99_ms']:.2f} ms (<= 5), max {r['tick_max_ms']:.1f} ms "
              f"(<= 50); late {r['late_ticks']}/{r['ticks']}, skipped {r['skipped_ticks']}")
        print(f"machine floor at the same time (bare timer in another process, no work): "
              f"p99 {f['p99_ms']:.2f} ms, max {f['max_ms']:.1f} ms, {f['late_pct']:.1f} % of "
              f"wake-ups later than 5 ms (ours: {100.0 * r['late_ticks'] / r['ticks']:.1f} %)")
        print(f"CPU work per tick p99 {r['work_p99_ms']:.2f} ms, max {r['work_max_ms']:.1f} ms "
              f"(load average {r['load_avg']:.1f} on {os.cpu_count()} cores)")
        print(f"clock drift {r['clock_drift_s'] * 1e6:.3f} us; setpoints sent / nominal "
              f"{r['setpoints_per_vehicle_vs_nominal']:.4f}")
        print(f"tracking RMS {r['tracking_rms_m']:.3f} m (<= 1.0), max {r['tracking_max_m']:.2f} m")
        print(f"capture position error p95 {r['capture_p95_m']:.3f} m (<= 1.5), "
              f"{r['captures']} captures")
        print(f"separation pause latency {r['pause_latency_ms']:.0f} ms (<= 200; negative: the "
              "monitor acted before the 200 Hz observer saw it)")
        print(f"ground-side CPU {r['cpu_pct']:.1f} % of one core (<= 25 at 20 Hz)")
        print(f"all landed: {r['landed']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
