"""The single-autopilot guard's figures (fleet.safety.single_autopilot): how much its rule has
to spare on one autopilot per link (false-alarm margin) and what a second autopilot gives, and
what the guard costs the preflight.

    .venv/bin/python bench/bench_single_autopilot.py [--runs 5] [--px4]

Simulated fleet (3 vehicles over MAVSDK on 127.0.0.1, the quick profile): ``--runs`` nominal
preflights and as many with the other seeded faults (GPS loss, link drop, drift, slow, low
battery, operator mode switch in the observation), then the seeded ``duplicate`` fault (25 m
east with the clocks alike; same place, clock 0.5 s behind). With ``--px4`` (PX4_BUILD_DIR):
three PX4 SIH instances (``--px4-instance-base`` 30, API ports ``--px4-port-base`` 14860+),
``--runs`` nominal preflights on them, then a second PX4 with uav1's system id through a relay
to uav1's ground port (instance base + 4), then a simulated autopilot with system id 1 sending
to that port. Nothing is armed: only connect and preflight run.

Per run and vehicle: the recording's age when the preflight started (the health wait and the
rest of the connection: what the guard reuses), the preflight's wall time, each stream's
reports and impossible steps (boot time back, jumps) against the threshold
(max(single_autopilot_min_steps, min_fraction x steps)), heartbeats against their bound.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import logging
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from sim_helpers import free_base_port

from fleet.errors import DuplicateAutopilot, PreflightFailed
from fleet.link import STAMPED, FleetConfig
from fleet.mission import FleetMission
from fleet.params import FlightTolerances
from fleet.safety import HEARTBEAT_SLACK, impossible_steps, report_positions_m
from fleet.sim import SimFleet, SimVehicleSpec, parse_fault
from planner.frames import enu_to_geodetic
from planner.io import Plan
from planner.params import GeoOrigin

log = logging.getLogger("bench_single_autopilot")
OTHER_FAULTS = ["uav1:gps_loss:1.5:1", "uav2:link_drop:2:0.6", "uav3:drift:0:0.3,0.2,0",
                "uav2:slow:0:0.5", "uav3:low_battery:1:60", "uav1:operator_mode:1:posctl"]


def _figures(m: FleetMission, tol: FlightTolerances, recorded_s: dict[str, float]
             ) -> dict[str, Any]:
    """Per vehicle: what its watch recorded, counted as the rule counts it."""
    out: dict[str, Any] = {}
    for vid, v in m.vehicles.items():
        w = v.telemetry.report_watch
        span_s = v.now_s() - w.started_s
        row: dict[str, Any] = {"recorded_before_preflight_s": round(recorded_s[vid], 2)}
        for stream in STAMPED:
            reps = w.reports(stream)
            pos = report_positions_m(reps) if stream == "GLOBAL_POSITION_INT" else None
            back, jumps, worst = impossible_steps(np.array([r.boot_s for r in reps]), pos, tol)
            need = max(tol.single_autopilot_min_steps,
                       tol.single_autopilot_min_fraction * max(0, len(reps) - 1))
            row[stream] = {"reports": len(reps), "back": back, "jumps": jumps,
                           "max_step_m": round(worst, 2), "threshold": round(need, 1)}
        row["heartbeats"] = len(w.heartbeats())
        row["heartbeats_max"] = round(tol.single_autopilot_heartbeat_factor
                                      * tol.single_autopilot_heartbeat_hz * span_s
                                      + HEARTBEAT_SLACK, 1)
        out[vid] = row
    return out


async def _preflight(plan: Plan, fleet: FleetConfig, tol: FlightTolerances) -> dict[str, Any]:
    m = FleetMission(plan, fleet, tol, safety())
    try:
        await m.connect()
        recorded = {vid: v.now_s() - v.telemetry.report_watch.started_s
                    for vid, v in m.vehicles.items()}
        t0 = time.monotonic()
        try:
            await m.preflight()
            outcome = "passed"
        except DuplicateAutopilot as err:
            outcome = f"DuplicateAutopilot {err.vehicle_ids}"
        except PreflightFailed as err:
            outcome = f"PreflightFailed {err}"
        wall_s = time.monotonic() - t0
        return {"outcome": outcome, "preflight_s": round(wall_s, 2),
                "vehicles": _figures(m, tol, recorded)}
    finally:
        await m.close()


def run_sim(runs: int) -> list[dict[str, Any]]:
    plan = synthetic_plan(3)
    tol = tolerances(health_timeout_s=30.0)
    cases = ([("nominal", [])] * runs + [("other faults", OTHER_FAULTS)] * runs
             + [("duplicate 25 m east, clocks alike", ["uav2:duplicate:0"]),
                ("duplicate same place, clock 0.5 s behind", ["uav2:duplicate:0.5:0,0"])])
    rows = []
    for name, faults in cases:
        base = free_base_port(3)
        with sim_for(plan, base, params=QUICK_SIM, faults=[parse_fault(f) for f in faults]):
            rows.append({"case": f"sim: {name}",
                         **asyncio.run(_preflight(plan, fleet_for(3, base), tol))})
    return rows


def run_px4(runs: int, instance_base: int, port_base: int) -> list[dict[str, Any]]:
    from px4_helpers import Px4Fleet, homes_for, px4_build_dir
    from test_fly_px4 import UdpRelay, _home_east_of

    build = px4_build_dir()
    if build is None:
        raise SystemExit("--px4 needs PX4_BUILD_DIR (a PX4 SITL build, or ../shared/px4-sih)")
    plan = synthetic_plan(3, side_m=6.0, n_captures=2)
    tol = tolerances(connect_timeout_s=30.0, health_timeout_s=60.0)
    rows = []
    with tempfile.TemporaryDirectory(prefix="bench-sysid-") as tmp:
        px4 = Px4Fleet(build, Path(tmp) / "rig", 3, instance_base, port_base, homes_for(plan))
        try:
            px4.start()
            for _ in range(runs):
                rows.append({"case": "px4: nominal 3 vehicles",
                             **asyncio.run(_preflight(plan, px4.fleet(), tol))})
            second = Px4Fleet(build, Path(tmp) / "second", 1, instance_base + 4,
                              port_base + 10, _home_east_of(homes_for(plan), 25.0))
            relay = UdpRelay(port_base + 10, port_base).start()
            try:
                second.start()
                if not relay.heard.wait(60.0):  # talking before the fleet connects
                    raise SystemExit("the second PX4 sent nothing")
                rows.append({"case": "px4: a second PX4 (sysid 1, 25 m east) on uav1's port",
                             **asyncio.run(_preflight(plan, px4.fleet(), tol))})
            finally:
                second.stop()
                relay.stop()
            home = enu_to_geodetic(np.array([25.0, 0.0, 0.0]), plan.origin)
            spec = SimVehicleSpec(1, GeoOrigin(lat=float(home[0]), lon=float(home[1]),
                                               alt=float(home[2])), "twin", target_port=port_base)
            with SimFleet([spec], params=QUICK_SIM):
                rows.append({"case": "px4: a simulated autopilot (sysid 1) on uav1's port",
                             **asyncio.run(_preflight(plan, px4.fleet(), tol))})
        finally:
            px4.stop()
    return rows


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--px4", action="store_true", help="also on PX4 SIH (PX4_BUILD_DIR)")
    ap.add_argument("--skip-sim", action="store_true", help="PX4 SIH only")
    ap.add_argument("--px4-instance-base", type=int, default=30)
    ap.add_argument("--px4-port-base", type=int, default=14860)
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    rows = [] if args.skip_sim else run_sim(args.runs)
    if args.px4:
        rows += run_px4(args.runs, args.px4_instance_base, args.px4_port_base)
    for row in rows:
        print(json.dumps(row))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
