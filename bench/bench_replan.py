"""Time from a vehicle's drop to the re-planned trajectories flying (issue 14, part 2).

    .venv/bin/python bench/bench_replan.py --plan school.plan.json [--drops 3] [--dropped uav2]

The daemon's path, without the vehicles: the plan's scene is prepared in the daemon's planning
worker process (``daemon.service.replan_ops.prepare_in_worker``, once, as at flight start); then for
drops at evenly spread mission times the event loop builds the request as ``fleet.mission.dropout``
does
(captures taken up to the drop, the others' planned states at the splice time
``drop + replan_splice_lead_s``, the dropped vehicle's column), sends it to the worker
(``replan_in_worker``) and gets the re-plan back. Per drop it prints the worker's compute time,
the round trip seen from the event loop (pickling both ways included) and the time from the drop
to the new trajectories flying: ``max(round trip, splice lead)`` when the re-plan arrives before
the splice time (the fleet swaps them in at once; they take over exactly at the splice time),
else the re-plan missed its splice and the fleet pauses (reported as such). Beside it, as the
guide asks, the bare-timer floor (bench/bench_timer.py) measured in another process at the same
time: the machine's own lateness, which every figure here includes.

Without ``--plan`` it plans the scene given by ``--scene`` (default school, defaults; minutes).
"""

from __future__ import annotations

import argparse
import asyncio
import multiprocessing as mp
import os
import statistics
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_timer import summary, timer_child  # bench/ is on sys.path: the script directory

from daemon.service import PlanningWorker
from fleet.params import FlightTolerances
from planner.io import read_plan, write_plan
from planner.mission import drop_keepout
from planner.params import ReplanParams


def _request(plan: Any, dropped: str, t_drop: float, lead_s: float) -> dict[str, Any]:
    t_s = t_drop + lead_s
    done = {v.id: [c for c in v.captures if c.t_s <= (t_drop if v.id == dropped else t_s)]
            for v in plan.vehicles}
    states = {v.id: (v.trajectory.position(t_s), v.trajectory.derivative(t_s, 1),
                     v.trajectory.derivative(t_s, 2)) for v in plan.vehicles if v.id != dropped}
    vp = next(v for v in plan.vehicles if v.id == dropped)
    ground = float(min(v.launch_enu[2] for v in plan.vehicles))
    ko = drop_keepout(vp.trajectory.position(t_drop), ground, ReplanParams())
    return {"plan": plan, "done": done, "states": states, "t_splice_s": t_s,
            "dropped": [dropped], "keepouts": [ko]}


async def run(plan_path: str, dropped: str, n_drops: int, lead_s: float) -> list[dict[str, Any]]:
    plan = read_plan(plan_path)
    worker = PlanningWorker()
    worker.start()
    try:
        t0 = time.monotonic()
        await worker.call("daemon.service.replan_ops:prepare_in_worker",
                          {"plan_path": plan_path}, 900)
        print(f"worker start + scene preparation: {time.monotonic() - t0:.1f} s")
        vp = next(v for v in plan.vehicles if v.id == dropped)
        own_end = max(c.t_s for c in vp.captures)
        out = []
        for k in range(n_drops):
            t_drop = own_end * (k + 1) / (n_drops + 1)
            req = _request(plan, dropped, t_drop, lead_s)
            t1 = time.monotonic()
            try:
                res = (await worker.call("daemon.service.replan_ops:replan_in_worker", {
                    "plan_path": plan_path, "request": req, "params": ReplanParams()}, 900)
                )["result"]
            except Exception as err:
                out.append({"t_drop_s": t_drop, "error": str(err)})
                print(f"drop at {t_drop:.0f} s: {err}")
                continue
            rtt = time.monotonic() - t1
            row = {"t_drop_s": t_drop, "compute_s": res.compute_s, "round_trip_s": rtt,
                   "flying_after_s": max(rtt, lead_s) if rtt < lead_s else None,
                   **{k2: res.summary()[k2] for k2 in ("added_time_s", "coverage_full",
                                                       "coverage_reachable", "expansions")}}
            out.append(row)
            print(row)
        return out
    finally:
        worker.kill()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--plan", help="plan file (default: plan --scene now)")
    ap.add_argument("--scene", default="school")
    ap.add_argument("--dropped", default="uav2")
    ap.add_argument("--drops", type=int, default=3)
    ap.add_argument("--lead-s", type=float, default=FlightTolerances().replan_splice_lead_s)
    args = ap.parse_args()
    path = args.plan
    if path is None:
        from planner.mission import plan_mission
        from planner.params import PlannerParams
        from planner.scene import build_scene

        path = f"/tmp/bench_replan_{args.scene}.plan.json"
        write_plan(plan_mission(build_scene(args.scene), PlannerParams(), 3, None, 0), path)
    ctx = mp.get_context("spawn")
    parent, child = ctx.Pipe()
    floor = ctx.Process(target=timer_child, args=(20.0, 3600.0, child), daemon=True)
    floor.start()
    rows = asyncio.run(run(path, args.dropped, args.drops, args.lead_s))
    parent.send("stop")
    fl = summary(parent.recv())
    floor.join(5.0)
    ok = [r for r in rows if "error" not in r]
    drops = ", ".join(f"{r['t_drop_s']:.0f}" for r in rows)
    print(f"\nplan {path}, drops of {args.dropped} at {drops} s, splice lead {args.lead_s:g} s")
    print("| re-plan compute (worker) median / max | round trip median / max | drop -> new "
          "trajectories flying | added time | coverage full plan / re-planned | "
          "bare-timer floor p99 / max |")
    print("|---|---|---|---|---|---|")
    if ok:
        c = [r["compute_s"] for r in ok]
        rt = [r["round_trip_s"] for r in ok]
        fly = [r["flying_after_s"] for r in ok]
        flying = ", ".join(f"{f:.1f} s" if f is not None else "missed" for f in fly)
        added = ", ".join(f"{r['added_time_s']:+.0f} s" for r in ok)
        print(f"| {statistics.median(c):.1f} / {max(c):.1f} s | {statistics.median(rt):.1f} / "
              f"{max(rt):.1f} s | {flying} | {added} | "
              + ", ".join(f"{r['coverage_full']:.1%} / {r['coverage_reachable']:.1%}"
                          for r in ok)
              + f" | {fl['p99_ms']:.0f} / {fl['max_ms']:.0f} ms |")
    print(f"load average {np.round(os.getloadavg(), 1).tolist()}")
    return 0 if ok and len(ok) == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
