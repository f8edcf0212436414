"""Sorties benchmark (issue 14, part 1): a mission longer than a battery, split into sorties.

School, 3 vehicles, a "25-minute battery": capacity = 25 min of hover at the energy model's hover
power (planner.energy, Phantom 4 RTK class: about 155 W, so about 65 Wh), ``reserve_pct`` 20 %,
a 5-minute swap. For our planner (planner.mission.outer_loop with ``planner.battery``) and for the
oblique
baseline (planner.baselines.oblique, split by the same planner.mission.sorties): the number of
sorties, each
sortie's duration and largest energy, the total mission time including take-offs, landings and
swaps; and the unsplit plan against the same battery (the gate's energy check:
planner.mission.sorties.sortie_energy_check) with its energy per vehicle.

    nice -n 10 .venv/bin/python bench/bench_sorties.py [--minutes 25] [--json-out FILE]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def _row(name: str, plan: Any, unsplit: Any, params: Any, t_s: float,
         problems: list[str]) -> dict[str, Any]:
    from planner.mission import sortie_energy_check

    sm = plan.metrics["sorties"]
    return {"method": name, "sorties": sm["n"], "sortie_s": [round(d) for d in sm["duration_s"]],
            "sortie_wh_max": [round(e, 1) for e in sm["energy_wh_max"]],
            "usable_wh": round(sm["usable_wh"], 1), "total_time_s": round(sm["total_time_s"]),
            "unsplit_time_s": round(unsplit.max_time_s),
            "unsplit_wh_max": round(sm["unsplit_energy_wh_max"], 1),
            "unsplit_flyable": not sortie_energy_check(unsplit, params.battery),
            "split_flyable": not sortie_energy_check(plan, params.battery),
            "sortie_problems": len(problems), "problems": problems,
            "time_s": round(t_s, 1)}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=25.0, help="battery: minutes of hover")
    ap.add_argument("--reserve", type=float, default=20.0)
    ap.add_argument("--swap", type=float, default=300.0)
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--scene", default="school")
    ap.add_argument("--methods", nargs="+", default=["ours", "oblique"])
    ap.add_argument("--json-out", default=None)
    args = ap.parse_args()

    from dataclasses import replace

    from planner.baselines import oblique_plan
    from planner.energy import EnergyParams
    from planner.mission import SortieContext, plan_mission, prepare, split_plan
    from planner.params import BatteryParams, PlannerParams
    from planner.scene import build_scene
    from planner.yardstick import check_plan

    ep = EnergyParams()
    cap = ep.hover_power_w() * args.minutes * 60 / 3600
    battery = BatteryParams(capacity_wh=cap, reserve_pct=args.reserve, swap_s=args.swap)
    params = PlannerParams(battery=battery)
    scene = build_scene(args.scene)
    rows = []
    prep = None
    for method in args.methods:
        t0 = time.monotonic()
        if method == "ours":
            split = plan_mission(scene, params, args.uavs)  # validates every sortie
            unsplit = replace(split, sorties=None)
            problems: list[str] = []
        else:
            unsplit = oblique_plan(scene, params.model_copy(update={"battery": BatteryParams()}),
                                   args.uavs)
            prep = prep or prepare(scene, params)
            z_safe = float(scene.top_z_m) + params.safety.d_clear_m + 3.0
            split = split_plan(unsplit, params, SortieContext(prep.search.safety, z_safe,
                                                              params, ep))
            inherited = check_plan(unsplit, params, prep.space.clearance_m,
                                   prep.space.error_bound_m)
            print(json.dumps({"unsplit_problems": inherited}), file=sys.stderr, flush=True)
            problems = [f"sortie {k}: {r}" for k, sp in enumerate(
                split.sortie_plans() if split.sorties else [], 1)
                for r in check_plan(sp, params, prep.space.clearance_m,
                                    prep.space.error_bound_m)]
        rows.append(_row(method, split, unsplit, params, time.monotonic() - t0, problems))
        print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print(f"\n{args.scene}, {args.uavs} vehicles, battery {cap:.1f} Wh ({args.minutes:g} min "
          f"hover at {ep.hover_power_w():.0f} W), reserve {args.reserve:g} %, swap "
          f"{args.swap:g} s\n")
    print("| method | unsplit max time | unsplit max energy | unsplit flyable | sorties | "
          "sortie durations | max sortie energy (usable) | total time with swaps |")
    print("|---|---|---|---|---|---|---|---|")
    for r in rows:
        print(f"| {r['method']} | {r['unsplit_time_s']} s | {r['unsplit_wh_max']} Wh | "
              f"{'yes' if r['unsplit_flyable'] else 'no (energy > battery)'} | {r['sorties']} | "
              f"{', '.join(str(d) for d in r['sortie_s'])} s | {max(r['sortie_wh_max'])} Wh "
              f"({r['usable_wh']} Wh) | {r['total_time_s']} s |")
    if args.json_out:
        Path(args.json_out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
