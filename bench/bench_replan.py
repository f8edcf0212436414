"""Time from a vehicle's drop to the re-planned trajectories flying (issue 14, part 2).

    .venv/bin/python bench/bench_replan.py --plan school.plan.json [--drops 3] [--dropped uav2]

The daemon's path, without the vehicles: the plan's scene is prepared in the daemon's planning
worker process by the daemon's re-planner (``daemon.service.replan_ops.attach_replanner``: the
fleet's ``LocalReplanner`` over ``WorkerPlanningExecutor``; ``warm``, once, as at flight start);
then for drops at evenly spread mission times the event loop builds the request as
``fleet.mission.dropout`` does (captures taken up to the drop, the others' planned states at
the splice time ``drop + replan_splice_lead_s``, the dropped vehicle's column), sends it to the
worker (``fleet.mission.replanner._worker_replan``) and gets the re-plan back. Per drop it prints
the worker's compute time, the round trip seen from the event loop (pickling both ways
included) and the time from the drop to the new trajectories flying: ``max(round trip, splice
lead)`` when the re-plan arrives before the splice time (the fleet swaps them in at once; they
take over exactly at the splice time),
else the re-plan missed its splice and the fleet pauses (reported as such). Beside it, as the
guide asks, the bare-timer floor (bench/bench_timer.py) measured in another process at the same
time: the machine's own lateness, which every figure here includes.

Without ``--plan`` it plans the scene given by ``--scene`` (default school, defaults; minutes).
"""

from __future__ import annotations

import argparse
import asyncio
import dataclasses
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

from daemon.service import PlanningWorker, WorkerPlanningExecutor
from fleet.mission import LocalReplanner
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


def _refine_request(plan: Any, res: Any, dropped: str, t_drop: float, t_s: float
                    ) -> dict[str, Any]:
    """The refinement as fleet.mission.refine builds it: from the re-planned trajectories and
    captures (applied), spliced at t_s."""
    vps = [dataclasses.replace(v, trajectory=res.trajectories[v.id], captures=[
        c for c in v.captures if c.t_s <= res.t_splice_s] + list(res.captures[v.id]))
        if v.id in res.trajectories else v for v in plan.vehicles]
    flown = dataclasses.replace(plan, vehicles=vps)
    req = _request(flown, dropped, t_drop, t_s - t_drop)
    req["done"][dropped] = [c for c in next(v for v in plan.vehicles if v.id == dropped).captures
                            if c.t_s <= t_drop]
    rp = ReplanParams()
    req["params"] = rp.model_copy(update={"max_expansions_total": rp.refine_max_expansions_total})
    return req


async def run(plan_path: str, dropped: str, n_drops: int, lead_s: float, refine_lead_s: float,
              refine: bool) -> list[dict[str, Any]]:
    plan = read_plan(plan_path)
    worker = PlanningWorker()
    worker.start()
    rep = LocalReplanner(plan_path, ReplanParams(), executor=WorkerPlanningExecutor(worker, 900))
    try:
        t0 = time.monotonic()
        await rep.warm()
        print(f"worker start + scene preparation: {time.monotonic() - t0:.1f} s")
        vp = next(v for v in plan.vehicles if v.id == dropped)
        own_end = max(c.t_s for c in vp.captures)
        out = []
        for k in range(n_drops):
            t_drop = own_end * (k + 1) / (n_drops + 1)
            req = _request(plan, dropped, t_drop, lead_s)
            t1 = time.monotonic()
            try:
                res = await rep(req)
            except Exception as err:
                out.append({"t_drop_s": t_drop, "error": str(err)})
                print(f"drop at {t_drop:.0f} s: {err}")
                continue
            rtt = time.monotonic() - t1
            row = {"t_drop_s": t_drop, "compute_s": res.compute_s, "cpu_s": res.compute_cpu_s,
                   "round_trip_s": rtt, "load_1min": os.getloadavg()[0],
                   "flying_after_s": max(rtt, lead_s) if rtt < lead_s else None,
                   **{k2: res.summary()[k2] for k2 in ("added_time_s", "coverage_full",
                                                       "coverage_reachable", "expansions",
                                                       "stop_reason")}}
            if refine and res.stop_reason.startswith("re-plan work budget"):
                t2 = t_drop + lead_s + refine_lead_s  # applied at once, refined from then on
                req2 = _refine_request(plan, res, dropped, t_drop, t2)
                t3 = time.monotonic()
                try:
                    r2 = await rep(req2)
                    rt2 = time.monotonic() - t3
                    row.update(refine_cpu_s=r2.compute_cpu_s, refine_round_trip_s=rt2,
                               refine_in_time=rt2 < refine_lead_s,
                               refine_added_time_s=r2.added_time_s,
                               refine_coverage=r2.coverage_reachable)
                except Exception as err:
                    row["refine_error"] = str(err)
            out.append(row)
            print(row, flush=True)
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
    ap.add_argument("--refine-lead-s", type=float,
                    default=FlightTolerances().replan_refine_lead_s)
    ap.add_argument("--no-refine", action="store_true", help="no refinement re-plan")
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
    rows = asyncio.run(run(path, args.dropped, args.drops, args.lead_s, args.refine_lead_s,
                           not args.no_refine))
    parent.send("stop")
    fl = summary(parent.recv())
    floor.join(5.0)
    ok = [r for r in rows if "error" not in r]
    drops = ", ".join(f"{r['t_drop_s']:.0f}" for r in rows)
    print(f"\nplan {path}, drops of {args.dropped} at {drops} s, splice lead {args.lead_s:g} s")
    print("| drop at (s) | re-plan CPU (worker) | round trip (wall) | load (1 min) | drop -> new "
          "trajectories flying | added time | coverage full plan / re-planned | refinement: CPU "
          "/ round trip / in time | refined: added time / coverage | bare-timer floor p99 / "
          "max |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for r in ok:
        fly = r["flying_after_s"]
        ref = (f"{r['refine_cpu_s']:.1f} s / {r['refine_round_trip_s']:.1f} s / "
               f"{'yes' if r['refine_in_time'] else 'NO'}" if "refine_cpu_s" in r else
               r.get("refine_error", "-"))
        refd = (f"{r['refine_added_time_s']:+.0f} s / {r['refine_coverage']:.1%}"
                if "refine_cpu_s" in r else "-")
        print(f"| {r['t_drop_s']:.0f} | {r['cpu_s']:.2f} s | {r['round_trip_s']:.1f} s | "
              f"{r['load_1min']:.1f} | "
              + (f"{fly:.1f} s" if fly is not None else "missed (pause, re-plan from the stop)")
              + f" | {r['added_time_s']:+.0f} s | {r['coverage_full']:.1%} / "
              f"{r['coverage_reachable']:.1%} | {ref} | {refd} | {fl['p99_ms']:.0f} / "
              f"{fl['max_ms']:.0f} ms |")
    if ok:
        c = [r["cpu_s"] for r in ok]
        rt = [r["round_trip_s"] for r in ok]
        print(f"CPU median / max {statistics.median(c):.2f} / {max(c):.2f} s; round trip "
              f"median / max {statistics.median(rt):.1f} / {max(rt):.1f} s")
    print(f"load average {np.round(os.getloadavg(), 1).tolist()}")
    return 0 if ok and len(ok) == len(rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
