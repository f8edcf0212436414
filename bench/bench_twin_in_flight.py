"""Would the single-autopilot rule hold as a continuous check in flight? Its false-alarm margin
over whole flights (fleet.safety.single_autopilot's rule, read over sliding windows of the
recorded reports), measured to decide whether to build one (docs/design-choices.md,
"Single-autopilot guard", "In flight").

    .venv/bin/python bench/bench_twin_in_flight.py [--runs 2] [--window-s 10]

The synthetic 3-vehicle plan (tests/fly_helpers.synthetic_plan) flown on the simulated fleet over
MAVSDK (quick profile) with the preflight's report watch kept on for the whole flight (its
``stop_watches`` made a no-op), per run: nominal; GPS lost and back, a link drop and an RC
pilot's mode switch in flight (the mission then ends failed after its land timeout: uav3 is the
pilot's); and the positive control, a second autopilot with uav2's system id that starts talking in
flight (``duplicate`` with AT in flight: a late starter, on the ground 25 m east). After landing,
for each vehicle and stream (GLOBAL_POSITION_INT: boot time and position; ATTITUDE: boot time),
the impossible steps over the whole flight and the most in any ``--window-s`` window of
reports, against the rule's threshold max(min_steps, min_fraction x steps in that window).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import sys
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from sim_helpers import free_base_port

import fleet.safety.preflight as preflight_mod
from fleet.link import POSITION_STREAM, STAMPED
from fleet.mission import FleetMission
from fleet.params import FlightTolerances
from fleet.safety import report_positions_m
from fleet.sim import parse_fault

RUN_GUARD_S = 150.0  # a mission still running then is paused for good: the bench lands it
SCENARIOS = {
    "nominal": [],
    # the RC pilot's POSCTL on uav3: the mission ends "failed" after its land timeout (uav3 is
    # the pilot's); without it the GPS losses paused the mission for good (nobody resumes)
    "gps loss, link drop, mode switch": ["uav1:gps_loss:14:2", "uav2:link_drop:16:1.0",
                                         "uav3:operator_mode:20:posctl"],
    "second autopilot from t=16 s (uav2)": ["uav2:duplicate:16"],
}


def bad_steps(reports: list[Any], positions: bool, tol: FlightTolerances) -> np.ndarray:
    """(n-1,) bool: the impossible steps of one stream, in arrival order."""
    boot = np.array([r.boot_s for r in reports])
    if len(boot) < 2:
        return np.zeros(0, dtype=bool)
    dt = np.diff(boot)
    bad = dt < 0
    pos = report_positions_m(reports) if positions else None
    if pos is not None:
        dist = np.linalg.norm(np.diff(pos, axis=0), axis=1)
        bad |= dist > tol.single_autopilot_speed_mps * dt + tol.single_autopilot_noise_m
    return bad


def worst_window(reports: list[Any], bad: np.ndarray, window_s: float,
                 tol: FlightTolerances) -> tuple[int, float]:
    """(the most impossible steps among the reports that arrived within ``window_s``, the
    rule's threshold for that window)."""
    t = np.array([r.t_s for r in reports[1:]])
    best, thr = 0, float(tol.single_autopilot_min_steps)
    for i in range(len(t)):
        j = np.searchsorted(t, t[i] + window_s)
        k = int(bad[i:j].sum())
        if k > best:
            best = k
            thr = max(tol.single_autopilot_min_steps, tol.single_autopilot_min_fraction * (j - i))
    return best, thr


async def fly_one(faults: list[str], window_s: float) -> dict[str, Any]:
    plan = synthetic_plan(3)
    base = free_base_port(3)
    tol = tolerances(health_timeout_s=30.0)
    out: dict[str, Any] = {}
    with sim_for(plan, base, params=QUICK_SIM, faults=[parse_fault(f) for f in faults]) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())
        try:
            await m.connect()
            await m.preflight()
            run = asyncio.create_task(m.run())
            done, _ = await asyncio.wait({run}, timeout=RUN_GUARD_S)
            if not done:  # paused for good (nobody resumes here): land it
                out["stuck"] = str(m.phase)
                await m.land()
            res = await run
            out["phase"] = str(res.phase) + (f" (stuck {out['stuck']}: landed)"
                                             if "stuck" in out else "")
            for vid, v in m.vehicles.items():
                for stream in STAMPED:
                    reps = v.telemetry.report_watch.reports(stream)
                    bad = bad_steps(reps, stream == POSITION_STREAM, tol)
                    out[(vid, stream)] = (len(reps), int(bad.sum()),
                                          *worst_window(reps, bad, window_s, tol))
        finally:
            await m.close()
        out["twins"] = len(sim.twins)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=2)
    ap.add_argument("--window-s", type=float, default=10.0)
    ap.add_argument("--only", default=None, help="scenarios whose name contains this")
    args = ap.parse_args()
    logging.basicConfig(level=logging.ERROR)
    preflight_mod.stop_watches = lambda _vehicles: None  # type: ignore[assignment]
    print(f"| scenario (run) | phase | vehicle | stream | reports | impossible | most in "
          f"{args.window_s:.0f} s (threshold) |")
    print("|---|---|---|---|---|---|---|")
    for name, faults in SCENARIOS.items():
        if args.only and args.only not in name:
            continue
        for run in range(args.runs):
            r = asyncio.run(fly_one(faults, args.window_s))
            for key, val in r.items():
                if isinstance(key, tuple):
                    n, bad, most, thr = val
                    print(f"| {name} ({run + 1}) | {r['phase']} | {key[0]} | {key[1]} | {n} | "
                          f"{bad} | {most} ({thr:.1f}) |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
