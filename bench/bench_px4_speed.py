"""Does the whole stack honour ``PX4_SIM_SPEED_FACTOR``? The same mission on three PX4 SIH
instances at each factor, with wall-clock phase durations and PX4's own clock rate.

    PX4_BUILD_DIR=../shared/px4-sih .venv/bin/python bench/bench_px4_speed.py [--factors 1,2]

Per factor (PX4 booted fresh on private instances 30-32, API ports 14790+): PX4's clock rate
against the wall clock (``px4-listener`` timestamps 5 s apart), the HEARTBEAT interval on the
wall clock, boot -> healthy, takeoff (command -> every vehicle hovering), executing, landing (->
every vehicle disarmed), the mission's outcome, captures and tracking RMS. The mission clock,
setpoint rate, MAVSDK's and our timeouts run on the wall clock: whatever PX4 does faster shows
in the autonomous phases only.
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

from fly_helpers import synthetic_plan
from px4_helpers import Px4Fleet, homes_for, px4_build_dir, usable_build

from fleet.mission import FleetMission, FlightEvent
from fleet.params import FlightTolerances
from planner.params import SafetyParams

INSTANCE_BASE = 30
API_PORT_BASE = 14790


def px4_time_us(px4: Px4Fleet, instance: int, wait_s: float = 20.0) -> float | None:
    """PX4's hrt clock (us) of ``instance`` now, read through its module client (a message's
    timestamp plus its age, which the listener prints); retried until PX4 answers."""
    exe = usable_build(px4.build, px4.run_dir) / "bin" / "px4-listener"
    end = time.monotonic() + wait_s
    while time.monotonic() < end:
        out = subprocess.run([str(exe), "--instance", str(instance), "vehicle_status", "-n",
                              "1"], capture_output=True, text=True, timeout=10,
                             check=False).stdout
        m = re.search(r"timestamp: (\d+) \(([0-9.]+) seconds ago\)", out)
        if m:
            return int(m.group(1)) + float(m.group(2)) * 1e6
        time.sleep(0.5)
    return None


def clock_rate(px4: Px4Fleet, gap_s: float = 5.0) -> float:
    a, wa = px4_time_us(px4, INSTANCE_BASE), time.monotonic()
    time.sleep(gap_s)
    b, wb = px4_time_us(px4, INSTANCE_BASE), time.monotonic()
    if a is None or b is None:
        return float("nan")
    return (b - a) * 1e-6 / (wb - wa)


async def fly(px4: Px4Fleet, t_boot: float) -> dict[str, Any]:
    plan = synthetic_plan(3, side_m=6.0, n_captures=2)
    tol = FlightTolerances(connect_timeout_s=30.0, health_timeout_s=60.0, takeoff_timeout_s=60.0,
                           land_timeout_s=90.0, setpoint_lead_s=0.06, deadman_stall_s=1.0)
    m = FleetMission(plan, px4.fleet(), tol, SafetyParams())
    marks: dict[str, float] = {}

    def on_event(e: FlightEvent) -> None:
        key = e.message if e.kind == "phase" else e.kind
        marks.setdefault(key, time.monotonic())

    m.on_event.append(on_event)
    beats: list[float] = []

    async def watch_heartbeats() -> None:
        last = None
        while True:
            hb = m.vehicles["uav1"].telemetry.last_heartbeat_s
            if hb != last:
                beats.append(hb)
                last = hb
            await asyncio.sleep(0.005)

    await m.connect()
    hb_task = asyncio.create_task(watch_heartbeats())
    try:
        await m.preflight()
        t_healthy = time.monotonic()
        res = await m.run()
    finally:
        hb_task.cancel()
        await m.close()

    def at(*keys: str) -> float:
        for k in keys:
            for name, t in marks.items():
                if k in name:
                    return t
        return float("nan")

    iv = np.diff(beats[1:]) if len(beats) > 3 else np.array([np.nan])
    return {
        "boot_to_healthy_s": t_healthy - t_boot,
        "takeoff_s": at("takeoff -> executing", "-> executing") - at("preflight -> takeoff"),
        "executing_s": at("executing -> landing") - at("-> executing"),
        "landing_s": at("landing -> landed") - at("executing -> landing"),
        "phase": res.phase, "captures": f"{res.captures_taken}/{res.captures_planned}",
        "tracking_rms_m": max(res.tracking_rms_m.values()) if res.tracking_rms_m else float("nan"),
        "heartbeat_interval_s": float(np.median(iv)),
        "link_lost": sum(1 for e in m.events if e.kind == "link_lost"),
        "events": [e.kind for e in m.events if e.kind in ("deadman", "deadman_stall", "paused",
                                                           "failsafe_hold", "left_offboard")],
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--factors", default="1,2")
    args = ap.parse_args()
    logging.basicConfig(level=logging.WARNING, format="%(name)s: %(message)s")
    build = px4_build_dir()
    if build is None:
        raise SystemExit("needs PX4_BUILD_DIR (a PX4 SITL build, or ../shared/px4-sih)")
    plan = synthetic_plan(3, side_m=6.0, n_captures=2)
    rows = []
    for factor in (float(f) for f in args.factors.split(",")):
        with tempfile.TemporaryDirectory(prefix="bench-px4-speed-") as tmp:
            px4 = Px4Fleet(build, Path(tmp), 3, INSTANCE_BASE, API_PORT_BASE, homes_for(plan),
                           speed_factor=factor)
            t_boot = time.monotonic()
            try:
                px4.start()
                rate = clock_rate(px4)
                try:
                    r = asyncio.run(fly(px4, t_boot))
                except Exception as err:  # a failed flight is a finding here
                    r = {"phase": f"failed: {err!r}"}
                r["px4_clock_rate"] = rate
            finally:
                px4.stop()
        print(f"factor {factor:g}: {r}", flush=True)
        rows.append((factor, r))
    print("\n| factor | PX4 clock / wall | heartbeat interval s | boot -> healthy s | takeoff s "
          "| executing s | landing s | outcome | captures | tracking RMS m | link lost |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    def g(r: dict[str, Any], k: str, fmt: str = ".1f") -> str:
        v = r.get(k)
        return format(v, fmt) if isinstance(v, float) else str(v)

    for f, r in rows:
        print(f"| {f:g} | {g(r, 'px4_clock_rate', '.2f')} | "
              f"{g(r, 'heartbeat_interval_s', '.2f')} | "
              f"{g(r, 'boot_to_healthy_s')} | {g(r, 'takeoff_s')} | {g(r, 'executing_s')} | "
              f"{g(r, 'landing_s')} | {r.get('phase')} | {r.get('captures')} | "
              f"{g(r, 'tracking_rms_m', '.2f')} | {r.get('link_lost')} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
