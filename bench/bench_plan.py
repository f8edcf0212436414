"""Planner benchmark (issue 3, "Targets"): planning time, peak memory and quality vs baselines.

Every run is a separate process (so peak memory is per run: ru_maxrss of the child). Prints a
markdown table the README can include.

    .venv/bin/python bench/bench_plan.py                      # main: school, town, castle x
                                                             #   {ours, oblique, tsp,
                                                             #   ours-paper}, 3 vehicles
    .venv/bin/python bench/bench_plan.py --scenes demo        # any subset of scenes
    .venv/bin/python bench/bench_plan.py --methods ours tsp   # any subset of methods
                                                             #   (ours-paper: --preset paper)
    .venv/bin/python bench/bench_plan.py --sweep-uavs         # 1..9 vehicles on school (Table 5)
    .venv/bin/python bench/bench_plan.py --ablations          # Table 3/4, Figure 10 on school
    .venv/bin/python bench/bench_plan.py --growth             # school vs school4 (2 x 2 tiles),
                                                             #   budgets scaled by area
    .venv/bin/python bench/bench_plan.py --json-out FILE      # also write the rows as JSON
    .venv/bin/python bench/bench_plan.py --set search.energy_budget=1000   # override a param
    .venv/bin/python bench/bench_plan.py --equal-coverage tsp # also ours' photos pruned down
                                                             #   to TSP's coverage on the
                                                             #   planner's samples

Every method is measured by the same yardstick (planner.yardstick.figures, issue 13): held-out
coverage
at h' >= 8 / 12 / 16, photos, length, max / mean mission time, J re-timed by one rule and at
equal max mission time, energy in Wh and battery fraction; the issue-3 table follows it.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
YARDSTICK_KEYS = ("coverage_h8", "coverage_h12", "coverage_h16", "mean_h_holdout",
                  "n_holdout_samples", "mean_time_s", "energy_retimed", "max_time_retimed_s",
                  "energy_wh", "max_battery_fraction",
                  "energy_wh_retimed")  # planner.yardstick.figures

ABLATIONS: dict[str, dict[str, Any]] = {
    "full": {},
    "fitness: no k4 (beta_max)": {"allocation": {"k4": 0.0}},
    "fitness: no k5 (d_ave)": {"allocation": {"k5": 0.0}},
    "fitness: no k6 (d_delta)": {"allocation": {"k6": 0.0}},
    "objective: W1 only": {"search": {"b2": 0.0, "b3": 0.0}},
    "objective: W1 + W3": {"search": {"b2": 0.0}},
    "objective: W1 + W2": {"search": {"b3": 0.0}},
    "objective: no coverage term (k7 = 0)": {"recon": {"k7": 0.0}},
    "uniform tasks (no RLM)": {"search": {"task_mode": "uniform"}},
    "random task sequences": {"search": {"allocation_mode": "random"}},
    # our choices where the paper is vague (docs/design-choices.md), each undone alone
    "ours: no re-timing (time price 0)": {"search": {"time_price_jref_per_s": 0.0}},
    "ours: no mid-segment captures": {"search": {"mid_captures": False}},
    "ours: paper's d_ext (7 / 10 m)": {"search": {"d_ext_small_m": 7.0, "d_ext_large_m": 10.0}},
    "ours: paper's neighbour ball (3D tangent, z scale 1)": {
        "search": {"level_tangent": False, "neighbour_z_scale": 1.0}},
    "ours: no balancing (slack None)": {"search": {"balance_slack_s": None}},
}


def _params(update: dict[str, dict[str, Any]]) -> Any:
    from planner.params import PlannerParams

    p = PlannerParams()
    return p.model_copy(update={k: getattr(p, k).model_copy(update=v) for k, v in update.items()})


def run_one(kind: str, scene_name: str, n_uavs: int, update: dict[str, Any],
            equal_coverage: float | None = None, plan_out: str | None = None) -> dict[str, Any]:
    """One plan in this process; returns its metrics plus time and peak memory. With
    ``equal_coverage`` (another method's share of the planner's samples at h' >= good_h) also
    the photos and held-out figures of the plan pruned down to it (``at_equal_coverage``,
    planner.mission.equal_coverage). With ``plan_out`` the plan is also written there (a
    cache: bench/bench_photo_coverage.py)."""
    import resource

    from planner.scene import build_scene

    params = _params(update)
    if kind == "ours-paper":
        from planner.presets import with_preset

        params = with_preset(params, "paper")
    scene = build_scene(scene_name)
    t0 = time.monotonic()
    c0 = time.process_time()
    if kind in ("ours", "ours-paper"):
        from planner.mission import plan_mission

        plan = plan_mission(scene, params, n_uavs, None, params.seed, None)
    else:
        from planner.baselines import oblique_plan, tsp_plan

        plan = (oblique_plan if kind == "oblique" else tsp_plan)(scene, params, n_uavs, None)
    wall = time.monotonic() - t0
    cpu = time.process_time() - c0  # the planner is single-threaded: ~ its idle wall time
    if plan_out:
        from planner.io import write_plan

        write_plan(plan, Path(plan_out))
    from planner.yardstick import evaluate_plan

    # every figure recomputed from the plan's trajectories and captures (``reconfleet evaluate``)
    m = {**plan.metrics, **evaluate_plan(plan, yardstick=True)}
    if equal_coverage is not None:
        m["at_equal_coverage"] = _at_equal_coverage(plan, scene, params, equal_coverage)
    return {"kind": kind, "scene": scene_name, "n_uavs": n_uavs, "wall_s": round(wall, 1),
            "cpu_s": round(cpu, 1),
            "peak_mem_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 0),
            **{k: m.get(k) for k in ("n_views", "coverage", "mean_h", "total_energy",
                                     "total_length_m", "max_time_s", "min_separation_m",
                                     "min_clearance_m", "valid", "stop_reason", "rounds",
                                     *YARDSTICK_KEYS, "time_per_vehicle_s",
                                     "battery_fraction_per_vehicle", "survey_altitude_m",
                                     "capture_reaiming", "capture_pruning",
                                     "capture_pruning_split", "capture_exchanges",
                                     "at_equal_coverage")},
            "reasons": m.get("reasons", [])[:2]}


def _at_equal_coverage(plan: Any, scene: Any, params: Any, coverage: float) -> dict[str, Any]:
    """Photos and held-out figures of the plan's photos pruned down to ``coverage`` on the
    planner's samples (planner.mission.equal_coverage; the plan itself is not changed)."""
    from planner.mission import photos_at_coverage
    from planner.yardstick import holdout_coverage

    kept, rep = photos_at_coverage([list(v.captures) for v in plan.vehicles], scene, params,
                                   coverage)
    held = holdout_coverage(scene, params.camera, [c for caps in kept for c in caps])
    return {"to_coverage": coverage, "n_views": rep.n_after, "coverage": rep.coverage_after,
            **{k: held[k] for k in ("coverage_h8", "coverage_h12", "coverage_h16",
                                    "mean_h_holdout")}}


def spawn(kind: str, scene: str, n: int, update: dict[str, Any], label: str = "",
          equal_coverage: float | None = None, plan_out: str | None = None,
          nice: int = 0) -> dict[str, Any]:
    """``run_one`` in a child process (``nice``: its niceness increment, 0 for none)."""
    cmd = [*(["nice", "-n", str(nice)] if nice else []), sys.executable, __file__, "--single",
           json.dumps([kind, scene, n, update, equal_coverage, plan_out])]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, check=False)
    lines = [ln for ln in out.stdout.splitlines() if ln.startswith("{")]
    if out.returncode != 0 or not lines:
        err = (out.stderr.strip().splitlines() or ["?"])[-1]
        return {"kind": kind, "scene": scene, "n_uavs": n, "label": label, "error": err}
    row: dict[str, Any] = json.loads(lines[-1])
    row["label"] = label or kind
    print(f"  {row['label']:38s} {scene:7s} n={n}: {row['wall_s']} s ({row['cpu_s']} s CPU), "
          f"coverage "
          f"{row['coverage']:.3f}, energy {row['total_energy']:.1f}", file=sys.stderr)
    return row


def _fmt(v: Any, pct: bool = False, nd: int = 1) -> str:
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "NO"
    if isinstance(v, float):
        return f"{v:.1%}" if pct else f"{v:.{nd}f}"
    return str(v)


def table(rows: list[dict[str, Any]], first: str) -> str:
    head = (f"| {first} | scene | UAVs | plan time wall / CPU (s) | peak mem (MB) | views | "
            "coverage | "
            "mean h' | total energy (J/J_ref) | total length (m) | max time (s) | "
            "min sep (m) | valid | stop |")
    out = [head, "|" + "---|" * 14]
    for r in rows:
        if "error" in r:
            out.append(f"| {r.get('label', r['kind'])} | {r['scene']} | {r['n_uavs']} | "
                       f"error: {r['error']} |" + " |" * 10)
            continue
        out.append(
            f"| {r.get('label', r['kind'])} | {r['scene']} | {r['n_uavs']} | {r['wall_s']} / "
            f"{r.get('cpu_s', '-')} | "
            f"{_fmt(r['peak_mem_mb'], nd=0)} | {r['n_views']} | {_fmt(r['coverage'], True)} | "
            f"{_fmt(r['mean_h'], nd=2)} | {_fmt(r['total_energy'])} | "
            f"{_fmt(r['total_length_m'], nd=0)} | {_fmt(r['max_time_s'], nd=0)} | "
            f"{_fmt(r['min_separation_m'], nd=2)} | {_fmt(r['valid'])} | "
            f"{r.get('stop_reason') or '-'} |")
    return "\n".join(out)


def equal_time(rows: list[dict[str, Any]]) -> None:
    """Add ``energy_equal_time``: each method's re-timed J scaled (uniformly in time) to the
    longest re-timed maximum mission time among the rows of its scene (planner.traj.retime)."""
    from planner.traj import energy_at_time

    ok = [r for r in rows if "error" not in r]
    for sc in {r["scene"] for r in ok}:
        same = [r for r in ok if r["scene"] == sc]
        t_common = max(r["max_time_retimed_s"] for r in same)
        for r in same:
            r["t_common_s"] = t_common
            r["energy_equal_time"] = energy_at_time(r["energy_retimed"], r["max_time_retimed_s"],
                                                    t_common)


def yardstick_table(rows: list[dict[str, Any]]) -> str:
    """The issue-13 yardstick: held-out coverage, photos, times, J re-timed, Wh (per method)."""
    head = ("| method | scene | plan time wall / CPU (s) | photos | held-out h'>=8 | h'>=12 | "
            "h'>=16 | mean h' | planner's own coverage | length (km) | max / mean time (s) | "
            "J as planned | J re-timed | J at equal max time | energy (Wh) | max battery | "
            "valid |")
    out = [head, "|" + "---|" * 17]
    for r in rows:
        if "error" in r:
            out.append(f"| {r.get('label', r['kind'])} | {r['scene']} | error: {r['error']} |"
                       + " |" * 14)
            continue
        out.append(
            f"| {r.get('label', r['kind'])} | {r['scene']} | {r['wall_s']} / "
            f"{r.get('cpu_s', '-')} | {r['n_views']} | "
            f"{_fmt(r['coverage_h8'], True)} | {_fmt(r['coverage_h12'], True)} | "
            f"{_fmt(r['coverage_h16'], True)} | {_fmt(r['mean_h_holdout'], nd=2)} | "
            f"{_fmt(r['coverage'], True)} | {r['total_length_m'] / 1000:.1f} | "
            f"{r['max_time_s']:.0f} / {r['mean_time_s']:.0f} | {_fmt(r['total_energy'])} | "
            f"{_fmt(r['energy_retimed'], nd=2)} | {_fmt(r.get('energy_equal_time'), nd=2)} | "
            f"{_fmt(r['energy_wh'], nd=0)} | {_fmt(r['max_battery_fraction'], True)} | "
            f"{_fmt(r['valid'])} |")
    return "\n".join(out)


def equal_coverage_table(rows: list[dict[str, Any]], ref: str) -> str:
    """Ours' photos as planned and pruned down to ``ref``'s planner-sample coverage, beside
    ``ref``'s photos, with the held-out figures of each (planner.mission.equal_coverage)."""
    out = ["| scene | photos ours / pruned to ref's coverage / ref | own coverage ours / "
           "pruned / ref | held-out h'>=12 ours / pruned / ref | pruned photos / ref's |",
           "|" + "---|" * 5]
    ok = [r for r in rows if "error" not in r]
    for sc in dict.fromkeys(r["scene"] for r in ok):
        o = next((r for r in ok if r["scene"] == sc and r["kind"] == "ours"), None)
        b = next((r for r in ok if r["scene"] == sc and r["kind"] == ref), None)
        if o is None or b is None or not o.get("at_equal_coverage"):
            continue
        e = o["at_equal_coverage"]
        out.append(f"| {sc} | {o['n_views']} / {e['n_views']} / {b['n_views']} | "
                   f"{_fmt(o['coverage'], True)} / {_fmt(e['coverage'], True)} / "
                   f"{_fmt(b['coverage'], True)} | {_fmt(o['coverage_h12'], True)} / "
                   f"{_fmt(e['coverage_h12'], True)} / {_fmt(b['coverage_h12'], True)} | "
                   f"{e['n_views'] / max(b['n_views'], 1):.2f}x |")
    return "\n".join(out)


# the planner's absolute budgets (SearchParams): a like-for-like growth figure scales each by
# the footprint area, so a larger scene stops on the same rule (the coverage target), not on a
# budget sized for a smaller one
AREA_BUDGETS = ("energy_budget", "max_expansions_total", "max_rounds")


def _area_ratio(scene: str, ref: str = "school") -> float:
    from planner.scene import build_scene

    return round(build_scene(scene).footprint_area_m2 / build_scene(ref).footprint_area_m2, 3)


def per_area_budgets(base: dict[str, dict[str, Any]], scene: str, ref: str
                     ) -> dict[str, dict[str, Any]]:
    """``base`` with the search's absolute budgets (AREA_BUDGETS, from base or the defaults)
    times scene's footprint area / ref's (school4 / school: 4)."""
    from planner.params import SearchParams

    ratio = _area_ratio(scene, ref)
    sp = {**SearchParams().model_dump(), **base.get("search", {})}
    search = dict(base.get("search", {}))
    for k in AREA_BUDGETS:
        if sp[k] is not None:
            v = sp[k] * ratio
            search[k] = round(v) if isinstance(sp[k], int) else v
    return {**base, "search": search}


def parse_sets(items: list[str]) -> dict[str, dict[str, Any]]:
    """``--set MODEL.FIELD=VALUE`` items (JSON values) as ``{model: {field: value}}``: the
    parameter overrides of every bench that plans (bench_plan, bench_photo_coverage,
    bench_group_rounds)."""
    out: dict[str, dict[str, Any]] = {}
    for item in items:
        key, _, val = item.partition("=")
        model, _, fld = key.partition(".")
        out.setdefault(model, {})[fld] = json.loads(val)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--single", help=argparse.SUPPRESS)
    ap.add_argument("--scenes", nargs="+", default=["school", "town", "castle"])
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--no-baselines", action="store_true")
    ap.add_argument("--sweep-uavs", action="store_true", help="1..9 vehicles on school")
    ap.add_argument("--ablations", action="store_true", help="ablations on school")
    ap.add_argument("--growth", action="store_true",
                    help="cost growth: ours on school and school4 (school tiled 2 x 2)")
    ap.add_argument("--json-out", default=None)
    ap.add_argument("--methods", nargs="+", default=None,
                    choices=("ours", "oblique", "tsp", "ours-paper"),
                    help="methods of the main comparison (default: all four)")
    ap.add_argument("--set", action="append", default=[], metavar="MODEL.FIELD=VALUE",
                    help="override a planner parameter for every run, e.g. "
                    "search.energy_budget=1000 (JSON value)")
    ap.add_argument("--equal-coverage", choices=("tsp", "oblique"), default=None,
                    help="run this baseline first on each scene and report ours' photos "
                    "pruned down to its coverage on the planner's samples")
    a = ap.parse_args(argv)
    base = parse_sets(a.set)
    if a.single:
        kind, scene, n, update, eq, *out = json.loads(a.single)
        print(json.dumps(run_one(kind, scene, n, update, eq, *out)))
        return 0
    rows: list[dict[str, Any]] = []
    if a.sweep_uavs:
        for n in range(1, 10):
            rows.append(spawn("ours", "school", n, base, f"ours, {n} UAVs"))
        print("### Vehicle count on school (paper Table 5)\n")
        print(table(rows, "run"))
    elif a.growth:
        for sc in ("school", "school4"):
            upd = per_area_budgets(base, sc, "school")
            rows.append(spawn("ours", sc, a.uavs, upd, f"ours, budgets x{_area_ratio(sc):g}"))
        print("### Cost growth: school and school tiled 2 x 2 (budgets per area)\n")
        print(table(rows, "method"))
        ok = [r for r in rows if "error" not in r]
        if len(ok) == 2:
            print(f"\nplanning time ratio school4 / school: wall "
                  f"{ok[1]['wall_s'] / ok[0]['wall_s']:.2f}x, CPU "
                  f"{ok[1]['cpu_s'] / ok[0]['cpu_s']:.2f}x (target <= 5x); held-out h' >= 12 "
                  f"{_fmt(ok[0]['coverage_h12'], True)} / {_fmt(ok[1]['coverage_h12'], True)}")
    elif a.ablations:
        for label, upd in ABLATIONS.items():
            merged = {k: {**base.get(k, {}), **upd.get(k, {})} for k in {*base, *upd}}
            rows.append(spawn("ours", "school", a.uavs, merged, label))
        print("### Ablations on school (paper Tables 3, 4 and Figure 10)\n")
        print(table(rows, "variant"))
    else:
        kinds = a.methods or (["ours"] if a.no_baselines
                              else ["ours", "oblique", "tsp", "ours-paper"])
        if a.equal_coverage and a.equal_coverage not in kinds:
            kinds = [a.equal_coverage, *kinds]
        for sc in a.scenes:
            ref: float | None = None
            for k in sorted(kinds, key=lambda k: k != a.equal_coverage):  # the reference first
                row = spawn(k, sc, a.uavs, base, "", ref if k == "ours" else None)
                if k == a.equal_coverage and "error" not in row:
                    ref = row["coverage"]
                rows.append(row)
                if a.json_out:  # keep what is measured if a later run fails
                    Path(a.json_out).write_text(json.dumps(rows, indent=1))
        equal_time(rows)
        print(f"### Planner vs baselines, {a.uavs} vehicles\n")
        print(yardstick_table(rows))
        if a.equal_coverage:
            print(f"\n### Ours at {a.equal_coverage}'s coverage on the planner's samples\n")
            print(equal_coverage_table(rows, a.equal_coverage))
        print()
        print(table(rows, "method"))
    if a.json_out:
        Path(a.json_out).write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
