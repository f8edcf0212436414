"""Every baseline plan through the shared validity check (issue 13 part 1: "baselines as users fly
them ... all checked with the same validity check").

    cd /tmp/DIR && nice -n 10 /work/main/.venv/bin/python bench/bench_baseline_validity.py \\
        [--scenes castle town school demo tower statue] [--uavs 3] \\
        [--targets 0.90 0.92 ...] [--methods tsp oblique [ours-paper]] [--json-out rows.json]

For each scene and vehicle count: TSP's plans at every coverage target bench_photo_coverage
reads its curve at (``DEFAULT_TARGETS`` there, the default ``recon.target_fraction`` and town's
two extra targets 0.975 / 0.985; one greedy selection, ``planner.baselines.tsp_plans_at``) and
the oblique survey (``planner.baselines.oblique_plan``) and, with ``--methods ours-paper``,
bench_plan's "ours-paper" (the planner with ``--preset paper``), each checked by
``planner.yardstick.evaluate``'s validity check (the ``valid`` / ``reasons`` its ``finish_plan``
records: the same ``check_plan`` as ``reconfleet evaluate``). One row per plan: validity, the
reasons (the first two and their count), photos, max mission time, total length, energy (Wh,
``planner.energy.plan_energy``), the closest approach between vehicles and to another vehicle's
launch column. Every scene runs in a child process (niced by ``--nice``), one at a time; the
failures are listed at the end. Exit status 1 when a plan is not valid.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
from bench_photo_coverage import DEFAULT_TARGETS  # bench/ is on sys.path

ROOT = Path(__file__).resolve().parents[1]
EXTRA_TARGETS = (0.975, 0.985)  # town's curve in docs/benchmarks.md (h-photo11)
SCENES = ("castle", "town", "school", "demo", "tower", "statue")


def _row(scene: str, n: int, method: str, target: float | None, plan: Any) -> dict[str, Any]:
    from planner.energy import plan_energy

    m = plan.metrics
    reasons = list(m.get("reasons", []))
    return {"scene": scene, "n_uavs": n, "method": method, "target": target,
            "valid": bool(m.get("valid")), "n_reasons": len(reasons), "reasons": reasons[:2],
            "n_views": m.get("n_views"), "coverage": m.get("coverage"),
            "max_time_s": m.get("max_time_s"), "total_length_m": m.get("total_length_m"),
            "energy_wh": plan_energy(plan).get("energy_wh"),
            "min_separation_m": m.get("min_separation_m"),
            "min_column_distance_m": m.get("min_column_distance_m"),
            "tsp_stop": m.get("tsp_stop")}


def scene_rows(scene_name: str, n: int, targets: list[float], methods: list[str]
               ) -> list[dict[str, Any]]:
    """The rows of one scene and vehicle count (in this process)."""
    from planner.baselines import oblique_plan, tsp_plans_at
    from planner.params import PlannerParams
    from planner.scene import build_scene

    scene, params = build_scene(scene_name), PlannerParams()
    rows = []
    if "tsp" in methods:
        t0 = time.process_time()
        plans = tsp_plans_at(scene, params, targets, n, None)
        cpu = time.process_time() - t0
        for target, plan in zip(targets, plans, strict=True):
            rows.append({**_row(scene_name, n, "tsp", target, plan), "cpu_s": round(cpu, 1)})
    if "ours-paper" in methods:  # bench_plan's method: the planner with --preset paper
        from planner.mission import plan_mission
        from planner.presets import with_preset

        t0 = time.process_time()
        pp = with_preset(params, "paper")
        plan = plan_mission(scene, pp, n, None, pp.seed, None)
        rows.append({**_row(scene_name, n, "ours-paper", None, plan),
                     "cpu_s": round(time.process_time() - t0, 1)})
    if "oblique" in methods:
        t0 = time.process_time()
        plan = oblique_plan(scene, params, n)
        rows.append({**_row(scene_name, n, "oblique", None, plan),
                     "cpu_s": round(time.process_time() - t0, 1)})
    return rows


def _fmt(v: Any, nd: int = 0) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _target(t: float | None) -> str:
    return "-" if t is None else f"{t:g}"


def table(rows: list[dict[str, Any]]) -> str:
    out = ["| scene | n | method | target | valid | photos | max time (s) | length (m) | "
           "energy (Wh) | min sep (m) | min column dist (m) | reasons |", "|" + "---|" * 12]
    for r in rows:
        why = "; ".join(r["reasons"]) + (f" (+{r['n_reasons'] - 2} more)"
                                         if r["n_reasons"] > 2 else "")
        out.append(f"| {r['scene']} | {r['n_uavs']} | {r['method']} | "
                   f"{_target(r['target'])} | "
                   f"{'yes' if r['valid'] else 'NO'} | {r['n_views']} | "
                   f"{_fmt(r['max_time_s'])} | {_fmt(r['total_length_m'])} | "
                   f"{_fmt(r['energy_wh'], 1)} | {_fmt(r['min_separation_m'], 2)} | "
                   f"{_fmt(r['min_column_distance_m'], 2)} | {why} |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--child", help=argparse.SUPPRESS)
    ap.add_argument("--scenes", nargs="+", default=list(SCENES))
    ap.add_argument("--uavs", nargs="+", type=int, default=[3])
    ap.add_argument("--targets", nargs="+", type=float, default=None)
    ap.add_argument("--methods", nargs="+", default=["tsp", "oblique"],
                    choices=["tsp", "oblique", "ours-paper"])
    ap.add_argument("--nice", type=int, default=10, help="niceness increment of each child")
    ap.add_argument("--json-out", default=None)
    a = ap.parse_args(argv)
    if a.child:
        scene, n, targets, methods = json.loads(a.child)
        print(json.dumps(scene_rows(scene, n, targets, methods)))
        return 0
    from planner.params import ReconParams

    targets = sorted(set(a.targets) if a.targets else
                     {*DEFAULT_TARGETS, *EXTRA_TARGETS, ReconParams().target_fraction})
    rows: list[dict[str, Any]] = []
    for sc in a.scenes:
        for n in a.uavs:
            t0 = time.monotonic()
            load0 = os.getloadavg()[0]
            cmd = [*(["nice", "-n", str(a.nice)] if a.nice else []), sys.executable, __file__,
                   "--child", json.dumps([sc, n, targets, a.methods])]
            out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
            lines = [ln for ln in out.stdout.splitlines() if ln.startswith("[")]
            if out.returncode != 0 or not lines:
                print(f"{sc} n={n}: {(out.stderr.strip().splitlines() or ['?'])[-1]}",
                      file=sys.stderr)
                continue
            got = json.loads(lines[-1])
            rows += got
            bad = sum(not r["valid"] for r in got)
            print(f"  {sc} n={n}: {len(got)} plans, {bad} not valid, "
                  f"{time.monotonic() - t0:.0f} s wall, load {load0:.1f} -> "
                  f"{os.getloadavg()[0]:.1f}", file=sys.stderr)
            if a.json_out:
                Path(a.json_out).write_text(json.dumps(rows, indent=1))
    print(table(rows))
    fails = [r for r in rows if not r["valid"]]
    print(f"\n{len(fails)} of {len(rows)} baseline plans not valid")
    for r in fails:
        print(f"- {r['scene']} n={r['n_uavs']} {r['method']} {r['target']}: "
              + "; ".join(r["reasons"]) + (f" (+{r['n_reasons'] - 2})" if r["n_reasons"] > 2
                                           else ""))
    return 1 if fails else 0


if __name__ == "__main__":
    raise SystemExit(main())
