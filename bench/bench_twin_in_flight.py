"""The single-autopilot guard in flight (fleet.mission.flight_watch): its false-alarm margin over
whole flights and what it does with a late starter, on the simulated fleet over MAVSDK and on
PX4 SIH (docs/design-choices.md, "Single-autopilot guard", "In flight"; docs/benchmarks.md).

    .venv/bin/python bench/bench_twin_in_flight.py [--runs 2]
    PX4_BUILD_DIR=../shared/px4-sih .venv/bin/python bench/bench_twin_in_flight.py --px4 \\
        [--px4-instance-base 30 --px4-port-base 14860]

The synthetic 3-vehicle plan (tests/fly_helpers.synthetic_plan) flown with the in-flight watch
as configured (GLOBAL_POSITION_INT only, the rule over the last 10 s read once a second), per
run. Simulated fleet (quick profile): nominal; wind (steady drag + gusts) with uav3 drifting,
then uav1's GPS lost 2 s late in the plan and a 1 s link drop on uav2 (the fleet pauses, uav1's
autopilot lands it; then the bench lands the rest); the positive control, a second autopilot
with uav2's system id (on the ground 25 m east) that starts talking a third into the plan. PX4
SIH (3 instances, booted once; SIH has no wind): nominal, and uav1's GPS lost for
``--gps-off-s`` mid-plan (EKF2 told to stop fusing GPS, EKF2_GPS_CTRL 0, then 7 again: it
dead-reckons, then resets onto the fix; SIH takes no ``failure gps off``), then flown home on
the planned return. Per vehicle: the
GLOBAL_POSITION_INT reports recorded over the whole flight and their impossible steps (boot
time back / jumps), and the watch's closest reading to its thresholds (``WatchMargin``: most
impossible steps in one reading against that reading's threshold, most heartbeats against
their bound).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import subprocess
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from px4_helpers import Px4Fleet, homes_for, px4_build_dir
from sim_helpers import free_base_port

from fleet.link import FleetConfig
from fleet.mission import FleetMission, recorded_steps
from fleet.params import FlightTolerances
from fleet.sim import parse_fault

ROOT = Path(__file__).resolve().parents[1]
RUN_GUARD_S = 240.0  # a run still going then is landed by the bench
Action = Callable[[FleetMission], Any]



async def fly(m: FleetMission, during: Action | None) -> dict[str, Any]:
    """Connect, preflight, run; ``during(m)`` (a coroutine function) runs once executing; the
    mission is landed if it did not end by itself."""
    out: dict[str, Any] = {}
    try:
        await m.connect()
        await m.preflight()
        run = asyncio.create_task(m.run())
        while m.phase != "executing" and not run.done():
            await asyncio.sleep(0.05)
        if during is not None and not run.done():
            await during(m)
        done, _ = await asyncio.wait({run}, timeout=RUN_GUARD_S)
        if not done:
            out["stuck"] = str(m.phase)
            await m.land()
        res = await run
        out["phase"] = str(res.phase) + (f" (stuck {out['stuck']}: landed)"
                                         if "stuck" in out else "")
        out["landed"] = all(res.landed.values())
    finally:
        await m.close()
    out["steps"] = recorded_steps(m)
    out["margin"] = dict(m.watch_margin)
    out["duplicates"] = [(e.vehicle_id, e.data.get("phase"), e.data.get("others"),
                          round(float(e.data.get("mono_s", 0.0)), 2))
                         for e in m.events if e.kind == "duplicate_autopilot"]
    out["kinds"] = sorted({e.kind for e in m.events if e.kind in (
        "gps_lost", "gps_regained", "link_lost", "left_offboard", "return", "safe_end",
        "failsafe_hold", "separation_warning")})
    return out


async def _wait_tau(m: FleetMission, tau_s: float) -> None:
    while m.mission_time_s < tau_s and m.phase in ("executing", "paused"):
        await asyncio.sleep(0.05)


def sim_scenarios() -> dict[str, tuple[dict[str, Any], Callable[[Any], Action | None]]]:
    """name -> (SimParams updates, sim -> the action during the flight)."""
    def nominal(_sim: Any) -> Action | None:
        return None

    def faults(sim: Any) -> Action:
        async def act(m: FleetMission) -> None:
            await _wait_tau(m, 1.0)
            parse_fault("uav3:drift:0:0.2,0.2,0").apply(sim.vehicle("uav3"))
            await _wait_tau(m, 0.7 * m.duration_s)
            parse_fault("uav1:gps_loss:0:2").apply(sim.vehicle("uav1"))
            parse_fault("uav2:link_drop:0:1.0").apply(sim.vehicle("uav2"))
            while not any(e.kind == "gps_regained" for e in m.events):
                await asyncio.sleep(0.1)
            await asyncio.sleep(2.0)
            await m.land()
        return act

    def twin(sim: Any) -> Action:
        async def act(m: FleetMission) -> None:
            await _wait_tau(m, m.duration_s / 3)
            m.emit("bench_twin_start", "the second autopilot starts")
            sim.start_duplicate(parse_fault("uav2:duplicate:0"))
        return act

    wind = {"wind_mean_ned_mps2": (0.4, -0.3, 0.0), "gust_std_mps2": 0.6}
    return {"nominal": ({}, nominal),
            "wind + drift, then GPS loss 2 s (uav1) and link drop 1 s (uav2)": (wind, faults),
            "second autopilot from a third into the plan (uav2)": ({}, twin)}


def run_sim(name: str, params_update: dict[str, Any],
            action_for: Callable[[Any], Action | None]) -> dict[str, Any]:
    plan = synthetic_plan(3)
    base = free_base_port(3)
    tol = tolerances(health_timeout_s=30.0)
    with sim_for(plan, base, params=QUICK_SIM.model_copy(update=params_update)) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        out = asyncio.run(fly(m, action_for(sim)))
        out["twins_airborne"] = [t.true_state().armed or t.true_state().in_air
                                 for t in sim.twins]
        start = next((e for e in m.events if e.kind == "bench_twin_start"), None)
        if start is not None and out["duplicates"]:
            out["named_after_s"] = round(out["duplicates"][0][3] - start.data["mono_s"], 2)
    return out


def px4_tol() -> FlightTolerances:
    """deploy/px4-sitl.yaml's flight keys (as tests/test_fly_px4.py flies them)."""
    flight = yaml.safe_load((ROOT / "deploy" / "px4-sitl.yaml").read_text())["flight"]
    keep = {k: v for k, v in flight.items()
            if k.startswith(("tracking_correction", "virtual_capture"))}
    return tolerances(connect_timeout_s=30.0, health_timeout_s=60.0, takeoff_timeout_s=45.0,
                      land_timeout_s=90.0, setpoint_lead_s=flight["setpoint_lead_s"],
                      deadman_stall_s=1.0, **keep)


def px4_client(px4: Px4Fleet, instance: int, name: str, *args: str) -> str:
    """Run one of PX4's module clients (``px4-param``, ...) against ``instance``."""
    shadow = px4.run_dir / "px4-build" / "bin" / name
    exe = shadow if shadow.exists() else px4.build / "bin" / name
    r = subprocess.run([str(exe), "--instance", str(instance), *args], capture_output=True,
                       text=True, timeout=10, check=False)
    return (r.stdout + r.stderr).strip()


def run_px4(args: argparse.Namespace) -> None:
    """Each run on three PX4 SIH booted fresh for it (a GPS-loss run leaves uav1 landed where
    its failsafe put it, away from its launch point: the next preflight would refuse)."""
    build = px4_build_dir()
    if build is None:
        raise SystemExit("--px4 needs PX4_BUILD_DIR (a PX4 SITL build, or ../shared/px4-sih)")
    plan = synthetic_plan(3, side_m=6.0, n_captures=2)  # the px4 tests' plan
    k0 = args.px4_instance_base

    def gps_off(px4: Px4Fleet) -> Action:
        # SIH takes no GPS failure injection (``failure gps off``: no ack, no effect, measured):
        # EKF2 stops fusing GPS instead (EKF2_GPS_CTRL 0), dead-reckons, and resets onto the fix
        # when it is fused again
        async def act(m: FleetMission) -> None:
            await _wait_tau(m, m.duration_s / 4)
            was = px4_client(px4, k0, "px4-param", "show", "EKF2_GPS_CTRL")
            said = px4_client(px4, k0, "px4-param", "set", "EKF2_GPS_CTRL", "0")
            m.emit("bench_gps_off", f"{was.splitlines()[1:2]} -> {said}")
            await asyncio.sleep(args.gps_off_s)
            m.emit("bench_gps_ok", px4_client(px4, k0, "px4-param", "set", "EKF2_GPS_CTRL", "7"))
            await asyncio.sleep(5.0)
            if m.phase in ("executing", "paused"):
                await m.return_home()  # the planned return of those still under control
        return act

    scenarios: dict[str, Callable[[Px4Fleet], Action | None]] = {
        "nominal": lambda _px4: None, f"GPS off {args.gps_off_s:g} s (uav1)": gps_off}
    for name, make in scenarios.items():
        if args.only and args.only not in name:
            continue
        for k in range(args.runs):
            with tempfile.TemporaryDirectory(prefix="bench-twin-px4-") as tmp:
                px4 = Px4Fleet(build, Path(tmp), 3, k0, args.px4_port_base, homes_for(plan))
                try:
                    px4.start()
                    fleet: FleetConfig = px4.fleet()
                    m = FleetMission(plan, fleet, px4_tol(), safety())
                    out = asyncio.run(fly(m, make(px4)))
                finally:
                    px4.stop()
            said = [e.message for e in m.events if e.kind.startswith("bench_gps")]
            report(f"PX4 SIH: {name} ({k + 1})", out, extra=said)


def report(title: str, out: dict[str, Any], extra: list[str] | None = None) -> None:
    print(f"\n{title}: phase {out['phase']}, all landed {out.get('landed')}, events "
          f"{out['kinds']}, duplicate_autopilot {out['duplicates']}"
          + (f", named {out['named_after_s']} s after the twin started"
             if "named_after_s" in out else "")
          + (f", twins airborne at the end {out['twins_airborne']}"
             if out.get("twins_airborne") else "") + (f"; {extra}" if extra else ""))
    print("| vehicle | GLOBAL_POSITION_INT reports | back | jumps | readings | most impossible "
          "in one reading (threshold) | most heartbeats (bound) |")
    print("|---|---|---|---|---|---|---|")
    for vid, (n, back, jumps) in sorted(out["steps"].items()):
        w = out["margin"].get(vid)
        wm = (f"{w.reads} | {w.most_steps} ({w.threshold_then:.1f}) | {w.most_heartbeats} "
              f"({w.heartbeats_max_then:.1f})") if w is not None else "- | - | -"
        print(f"| {vid} | {n} | {back} | {jumps} | {wm} |", flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1)
    ap.add_argument("--only", default=None, help="scenarios whose name contains this")
    ap.add_argument("--px4", action="store_true", help="PX4 SIH instead of the simulated fleet")
    ap.add_argument("--px4-instance-base", type=int, default=30)
    ap.add_argument("--px4-port-base", type=int, default=14860)
    ap.add_argument("--gps-off-s", type=float, default=8.0)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    if args.px4:
        run_px4(args)
        return 0
    for name, (update, action_for) in sim_scenarios().items():
        if args.only and args.only not in name:
            continue
        for k in range(args.runs):
            report(f"simulated fleet: {name} ({k + 1})", run_sim(name, update, action_for))
    return 0


if __name__ == "__main__":
    sys.exit(main())
