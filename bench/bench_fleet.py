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
import multiprocessing as mp
import signal
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import fleet_flight as flight  # bench/ is on sys.path: the script directory
from bench_timer import aligned_timer_child, summary
from fleet_figures import Arm, golden_arm, parity_arm, report
from fleet_flight import TICK_OPTIONS, fly
from fleet_scenario import ORIGIN, long_plan

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fleet.link import FleetConfig, VehicleConfig
from fleet.params import FlightTolerances
from planner.io import Plan

WINDOW_S = 20.0  # --window-s: the windows of the per-window ours / floor ratio
#: an --ab-* run: the A/B arm of a tick index, by which the report splits the send figures
AB_SPLIT: list[Arm | None] = [None]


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
    global WINDOW_S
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
    ap.add_argument("--deadman-s", type=float, default=flight.DEADMAN_PX4_S,
                    help="deadman_stall_s on PX4 (the simulated fleet keeps 0.5)")
    ap.add_argument("--dump", help="with --px4: write the PX4 run's figures and its tracking "
                    "error series (per vehicle, by mission time) to this JSON file")
    ap.add_argument("--sim-deadman-s", type=float, default=flight.DEADMAN_SIM_S,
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
    ap.add_argument("--ab-send-whole", action="store_true",
                    help="A/B in one run: half the ticks (fleet_figures.golden_arm) skip "
                    "PreparedRound.send_whole (one epoch check under the send gate) and go "
                    "through the dead-man's round and each vehicle's checks; the report splits "
                    "the send figures by arm (fleet_figures.golden_arm)")
    ap.add_argument("--watch-in-flight", choices=("on", "position", "off"), default="position",
                    help="the single-autopilot guard in flight (fleet.mission.flight_watch): "
                    "position, the default, GLOBAL_POSITION_INT only; on: ATTITUDE too (the "
                    "preflight's streams); off: single_autopilot_in_flight false")
    args = ap.parse_args()
    if args.watch_in_flight == "off":
        TICK_OPTIONS["single_autopilot_in_flight"] = False
    elif args.watch_in_flight == "on":
        import fleet.mission.flight_watch as flight_watch_mod
        from fleet.link import STAMPED
        flight_watch_mod.WATCHED = STAMPED  # type: ignore[misc]
    flight.SEND_PROBE = args.send_probe
    flight.AB_SEND_FIRST = args.ab_send_first
    flight.AB_SEND_WHOLE = args.ab_send_whole
    AB_SPLIT[0] = golden_arm if args.ab_send_whole else parity_arm if args.ab_send_first else None
    WINDOW_S = args.window_s
    PX4_INSTANCE_BASE, PX4_PORT_BASE = args.px4_instance_base, args.px4_port_base
    if args.gil_probe is not None:
        flight.GIL_PROBE_LATE_S = args.gil_probe * 1e-3

    flight.BRIDGE_AFTER_TICKS = args.bridge_after_ticks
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
    flight.DEADMAN_PX4_S = args.deadman_s
    flight.DEADMAN_SIM_S = args.sim_deadman_s
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    logging.getLogger("fleet").setLevel(logging.ERROR)
    plan = long_plan(args.minutes)
    print(f"plan: {len(plan.vehicles)} vehicles, {plan.vehicles[0].trajectory.duration_s:.0f} s "
          f"of mission time, {sum(len(v.captures) for v in plan.vehicles)} captures")
    rows: list[tuple[str, dict[str, Any]]] = []
    for k, rate in enumerate(float(r) for r in args.rates.split(",")):
        if not (args.px4 and args.no_sim):
            r, f = run_sim(plan, rate, args.base_port + 10 * k, args.minutes, args.stalls)
            report("simulated fleet", r, f, WINDOW_S, AB_SPLIT[0])
            rows.append((f"sim {rate:.0f} Hz", r))
        if args.px4:
            r, f = run_px4(plan, rate, args.minutes, args.stalls)
            report("PX4 SITL (SIH)", r, f, WINDOW_S, AB_SPLIT[0])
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
