"""Photos, max mission time and energy at matched held-out coverage (issue 13, part 2: "no more
photos than TSP for the same coverage"): the TSP baseline run to several coverage targets, read
off at ours' held-out coverage.

    cd /tmp/DIR && nice -n 10 /work/main/.venv/bin/python bench/bench_photo_coverage.py \\
        --cache CACHE [--scenes castle town school] [--uavs 3] \\
        [--targets 0.90 0.92 0.94 0.96 0.97 0.98 0.99] [--json-out rows.json]

1. The TSP curve: ``planner.baselines.tsp.tsp_plans_at`` runs TSP's greedy view selection
   once to the highest ``recon.target_fraction`` and builds one plan per target from the views
   chosen up to it (exactly the plan ``reconfleet baseline tsp`` makes with that target: the
   selection is sequential and seeded). Each plan is measured by the yardstick of
   bench/bench_plan.py (``evaluate_plan(plan, yardstick=True)``: held-out samples, the same
   rules for every method): photos, held-out coverage at h' >= 8 / 12 / 16, max mission time,
   energy (Wh) and the largest battery fraction, validity and the closest approach between
   vehicles and to another vehicle's launch column; and why its selection stopped (coverage
   target, ``TSP_MAX_VIEWS``, no gain).
2. Ours: the default plan and the plan with ``recon.group_stop`` true (bench_plan's ``run_one``:
   the same yardstick), with their photos also pruned down to TSP's coverage of the planner's
   samples at the default target (bench_plan's ``--equal-coverage tsp``: the other direction).
3. TSP's photos, max mission time and energy at ours' held-out h' >= 12, interpolated linearly
   between the two neighbouring curve points where the curve first reaches it
   (``planner.yardstick.value_at_coverage``; no extrapolation: "-" when the curve does not
   reach it). Ours' parameters are the defaults: nothing is tuned on the held-out samples.

Every plan is computed in a child process, one at a time (niced by ``--nice``), and cached in
``--cache`` (plan files and rows as JSON): a second run with the same arguments prints the
tables from the cache. The load average at each child's start and end is in its row.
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
from bench_plan import ROOT, parse_sets, spawn  # bench/ is on sys.path: the script directory

DEFAULT_TARGETS = (0.90, 0.92, 0.94, 0.96, 0.97, 0.98, 0.99)
VARIANTS: dict[str, dict[str, Any]] = {"default": {}, "group_stop": {"recon": {"group_stop": True}}}
ROW_KEYS = ("n_views", "coverage", "coverage_h8", "coverage_h12", "coverage_h16",
            "mean_h_holdout", "max_time_s", "mean_time_s", "energy_wh", "energy_wh_retimed",
            "max_time_retimed_s", "energy_retimed", "total_length_m", "valid", "reasons",
            "tsp_stop", "max_battery_fraction", "min_column_distance_m", "min_separation_m")
MATCHED_KEYS = ("n_views", "max_time_s", "energy_wh")


def tsp_curve(scene_name: str, n_uavs: int, targets: list[float], cache: str) -> dict[str, Any]:
    """TSP's plans at every target (one greedy selection), measured; plans written to cache."""
    import resource

    from planner.baselines import tsp_plans_at
    from planner.io import write_plan
    from planner.params import PlannerParams
    from planner.scene import build_scene
    from planner.yardstick import evaluate_plan

    load0 = os.getloadavg()[0]
    t0, c0 = time.monotonic(), time.process_time()
    plans = tsp_plans_at(build_scene(scene_name), PlannerParams(), targets, n_uavs, None)
    wall, cpu = time.monotonic() - t0, time.process_time() - c0
    rows = []
    for target, plan in zip(targets, plans, strict=True):
        write_plan(plan, Path(cache) / f"tsp-{scene_name}-n{n_uavs}-{target:.3f}.json")
        m = {**plan.metrics, **evaluate_plan(plan, yardstick=True)}
        rows.append({"target": target, **{k: m.get(k) for k in ROW_KEYS}})
    return {"scene": scene_name, "n_uavs": n_uavs, "targets": targets, "rows": rows,
            "wall_s": round(wall, 1), "cpu_s": round(cpu, 1),
            "peak_mem_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024),
            "load": [round(load0, 1), round(os.getloadavg()[0], 1)]}


def _cached(path: Path, make: Any) -> Any:
    if path.exists():
        return json.loads(path.read_text())
    out = make()
    if out is not None and "error" not in out:
        path.write_text(json.dumps(out, indent=1))
    return out


def run_tsp_curve(scene: str, n: int, targets: list[float], cache: Path, nice: int
                  ) -> dict[str, Any]:
    def make() -> dict[str, Any]:
        cmd = [*(["nice", "-n", str(nice)] if nice else []), sys.executable, __file__,
               "--tsp-curve", json.dumps([scene, n, targets, str(cache)])]
        out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
        lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
        if out.returncode != 0 or not lines:
            return {"error": (out.stderr.strip().splitlines() or ["?"])[-1]}
        res: dict[str, Any] = json.loads(lines[-1])
        print(f"  tsp curve {scene}: {res['wall_s']} s ({res['cpu_s']} s CPU), load "
              f"{res['load']}", file=sys.stderr)
        return res

    tag = "-".join(f"{t:.3f}" for t in targets)
    res: dict[str, Any] = _cached(cache / f"tsp-curve-{scene}-n{n}-{tag}.json", make)
    return res


def run_ours(variant: str, scene: str, n: int, prune_to: float | None, cache: Path, nice: int,
             extra: dict[str, dict[str, Any]] | None = None) -> dict[str, Any]:
    """Ours' plan of ``variant`` (VARIANTS; ``extra`` overrides on top, a variant of its own
    then: name it so, e.g. "group_stop+service60"), cached under its name."""
    upd = {k: {**VARIANTS[variant.split("+")[0]].get(k, {}), **(extra or {}).get(k, {})}
           for k in {*VARIANTS[variant.split("+")[0]], *(extra or {})}}

    def make() -> dict[str, Any]:
        load0 = os.getloadavg()[0]
        row = spawn("ours", scene, n, upd, f"ours {variant}", prune_to,
                    str(cache / f"ours-{variant}-{scene}-n{n}.plan.json"), nice)
        row["load"] = [round(load0, 1), round(os.getloadavg()[0], 1)]
        return row

    res: dict[str, Any] = _cached(cache / f"ours-{variant}-{scene}-n{n}.json", make)
    return res


def _pct(v: float | None) -> str:
    return "-" if v is None else f"{v:.1%}"


def _num(v: float | None, nd: int = 0) -> str:
    return "-" if v is None else f"{v:.{nd}f}"


def _ratio(a: float | None, b: float | None) -> str:
    return "-" if a is None or b is None or b == 0 else f"{a / b:.2f}x"


def curve_table(curves: list[dict[str, Any]]) -> str:
    out = ["| scene | TSP target | photos | held-out h'>=8 / 12 / 16 | planner's coverage | "
           "max / mean time (s) | energy (Wh) | valid | stop |", "|" + "---|" * 9]
    for c in curves:
        for r in c["rows"]:
            out.append(f"| {c['scene']} | {r['target']:g} | {r['n_views']} | "
                       f"{_pct(r['coverage_h8'])} / {_pct(r['coverage_h12'])} / "
                       f"{_pct(r['coverage_h16'])} | {_pct(r['coverage'])} | "
                       f"{_num(r['max_time_s'])} / {_num(r['mean_time_s'])} | "
                       f"{_num(r['energy_wh'])} | {'yes' if r['valid'] else 'NO'} | "
                       f"{r['tsp_stop']} |")
    return "\n".join(out)


def matched(curve: dict[str, Any], at: float, valid_only: bool = False) -> dict[str, Any]:
    """TSP's MATCHED_KEYS at held-out h' >= 12 coverage ``at`` (None where not reached) and
    the targets between which it is read; ``valid_only``: on the curve's valid plans only."""
    from planner.yardstick import coverage_bracket, value_at_coverage

    rows = [r for r in curve["rows"] if r["valid"] or not valid_only]
    if not rows:
        return {**dict.fromkeys(MATCHED_KEYS), "between": None, "valid": None}
    cov = [r["coverage_h12"] for r in rows]
    b = coverage_bracket(cov, at)
    out: dict[str, Any] = {k: value_at_coverage(cov, [r[k] for r in rows], at)
                           for k in MATCHED_KEYS}
    out["between"] = None if b is None else (rows[b.lo]["target"], rows[b.hi]["target"])
    out["valid"] = None if b is None else bool(rows[b.lo]["valid"] and rows[b.hi]["valid"])
    return out


def matched_table(curves: list[dict[str, Any]], ours: list[dict[str, Any]]) -> str:
    out = ["| scene | ours | ours: photos / held-out h'>=12 / max time / energy | TSP at ours' "
           "h'>=12: photos / max time / energy (between targets) | ours / TSP: photos / max "
           "time / energy | the same on TSP's valid plans only: ours / TSP |",
           "|" + "---|" * 6]
    for c in curves:
        for o in (r for r in ours if r["scene"] == c["scene"] and "error" not in r):
            t = matched(c, o["coverage_h12"])
            tv = matched(c, o["coverage_h12"], valid_only=True)
            valid_only = ("-" if tv["between"] is None else
                          " / ".join(_ratio(o[k], tv[k]) for k in MATCHED_KEYS)
                          + f" ({tv['between'][0]:g}-{tv['between'][1]:g})")
            btw = ("not reached: curve max " + _pct(max(r["coverage_h12"] for r in c["rows"]))
                   if t["between"] is None else f"{t['between'][0]:g}-{t['between'][1]:g}"
                   + ("" if t["valid"] else ", a neighbour NOT valid"))
            out.append(
                f"| {c['scene']} | {o['variant']} | {o['n_views']} / {_pct(o['coverage_h12'])} "
                f"/ {_num(o['max_time_s'])} s / {_num(o['energy_wh'])} Wh | "
                f"{_num(t['n_views'])} / {_num(t['max_time_s'])} s / {_num(t['energy_wh'])} Wh "
                f"({btw}) | {_ratio(o['n_views'], t['n_views'])} / "
                f"{_ratio(o['max_time_s'], t['max_time_s'])} / "
                f"{_ratio(o['energy_wh'], t['energy_wh'])} | {valid_only} |")
    return "\n".join(out)


def default_table(curves: list[dict[str, Any]], ours: list[dict[str, Any]], target: float
                  ) -> str:
    """At each method's default (TSP at ``target``) and the pruning direction (ours' photos
    pruned down to TSP's planner-sample coverage)."""
    out = ["| scene | ours | photos ours / TSP (ratio) | held-out h'>=12 ours / TSP | max time "
           "ours / TSP | energy ours / TSP | ours pruned to TSP's planner coverage: photos "
           "(/ TSP) / held-out h'>=12 | TSP's photos at the pruned set's held-out h'>=12 "
           "(pruned / it) |", "|" + "---|" * 8]
    for c in curves:
        b = next((r for r in c["rows"] if abs(r["target"] - target) < 1e-9), None)
        if b is None:
            continue
        for o in (r for r in ours if r["scene"] == c["scene"] and "error" not in r):
            e = o.get("at_equal_coverage") or {}
            tp = matched(c, e["coverage_h12"])["n_views"] if e else None
            out.append(
                f"| {c['scene']} | {o['variant']} | {o['n_views']} / {b['n_views']} "
                f"({_ratio(o['n_views'], b['n_views'])}) | {_pct(o['coverage_h12'])} / "
                f"{_pct(b['coverage_h12'])} | {_num(o['max_time_s'])} / "
                f"{_num(b['max_time_s'])} s ({_ratio(o['max_time_s'], b['max_time_s'])}) | "
                f"{_num(o['energy_wh'])} / {_num(b['energy_wh'])} Wh "
                f"({_ratio(o['energy_wh'], b['energy_wh'])}) | {e.get('n_views', '-')} "
                f"({_ratio(e.get('n_views'), b['n_views'])}) / {_pct(e.get('coverage_h12'))} | "
                f"{_num(tp)} ({_ratio(e.get('n_views'), tp)}) |")
    return "\n".join(out)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tsp-curve", help=argparse.SUPPRESS)
    ap.add_argument("--scenes", nargs="+", default=["castle", "town", "school"])
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--targets", nargs="+", type=float, default=list(DEFAULT_TARGETS))
    ap.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS))
    ap.add_argument("--cache", default="photo_coverage_cache",
                    help="directory for the plans and rows (created; reused when present)")
    ap.add_argument("--nice", type=int, default=10, help="niceness increment of each child")
    ap.add_argument("--set", action="append", default=[], metavar="MODEL.FIELD=VALUE",
                    help="also ours' last variant with these overrides (JSON values), labelled "
                    "VARIANT+TAG")
    ap.add_argument("--tag", default="set", help="the label of the --set variant")
    ap.add_argument("--json-out", default=None)
    a = ap.parse_args(argv)
    extra = parse_sets(a.set)
    if a.tsp_curve:
        scene, n, targets, cache = json.loads(a.tsp_curve)
        print(json.dumps(tsp_curve(scene, n, targets, cache)))
        return 0
    from planner.params import ReconParams

    default_target = ReconParams().target_fraction
    targets = sorted({*a.targets, default_target})
    cache = Path(a.cache).resolve()
    cache.mkdir(parents=True, exist_ok=True)
    curves, ours = [], []
    for sc in a.scenes:
        c = run_tsp_curve(sc, a.uavs, targets, cache, a.nice)
        if "error" in c:
            print(f"tsp curve {sc}: {c['error']}", file=sys.stderr)
            continue
        curves.append(c)
        base = next(r for r in c["rows"] if abs(r["target"] - default_target) < 1e-9)
        for v in a.variants:
            row = run_ours(v, sc, a.uavs, base["coverage"], cache, a.nice)
            ours.append({**row, "variant": v, "scene": sc})
        if a.set:
            v = f"{a.variants[-1]}+{a.tag}"
            row = run_ours(v, sc, a.uavs, base["coverage"], cache, a.nice, extra)
            ours.append({**row, "variant": v, "scene": sc})
    print(f"### TSP's curve, {a.uavs} vehicles\n")
    print(curve_table(curves))
    print("\n### TSP at ours' held-out h' >= 12 coverage (linear between curve points)\n")
    print(matched_table(curves, ours))
    print(f"\n### At the defaults (TSP at {default_target:g}) and ours pruned to TSP's "
          "coverage\n")
    print(default_table(curves, ours, default_target))
    if a.json_out:
        Path(a.json_out).write_text(json.dumps({"curves": curves, "ours": ours}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
