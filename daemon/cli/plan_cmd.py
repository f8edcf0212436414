"""``reconfleet plan | evaluate | show | export | baseline`` (issue 3, "Commands").

- ``plan SCENE [-c CONFIG] [--uavs N] [--seed S] [--preset paper] -o PLAN.json`` (presets:
  planner.params.PRESETS): plans the mission with a rich
  progress bar on stderr (coverage against the target), refuses to write an invalid plan (the
  planner raises PlanningError), writes atomically (planner.io.plan_json.write_plan). Exit 0: a
  complete plan; ``EXIT_INCOMPLETE`` (3): a valid plan was written but it stops short of its
  coverage target (a budget, no progress, max_rounds), marked incomplete in the file; 2: an
  error, nothing written.
- ``evaluate PLAN.json [--json]``: metrics recomputed from the plan (planner.yardstick.evaluate),
the
  yardstick (planner.yardstick.figures: held-out coverage, re-timed J, energy in Wh, battery
  fraction per
  vehicle) and the plan's completion (the file's record, and the recomputed coverage against the
  target); exit 1 when the plan is invalid.
- ``show PLAN.json -o FILE.png``: top and 3D views (daemon.reports.fig_plan).
- ``export PLAN.json --format qgc|geojson -o DIR`` (planner.io.export).
- ``baseline oblique|tsp SCENE -o PLAN.json [--uavs N]`` (planner.baselines.oblique, .tsp).
"""

from __future__ import annotations

import argparse
import json
import sys
from typing import Any

import numpy as np

from planner.presets import PRESETS, with_preset
from planner.yardstick import METRIC_KEYS, YARDSTICK_KEYS

EXIT_INCOMPLETE = 3  # plan: a valid plan written, short of its coverage target


def register(sub: Any) -> None:
    p = sub.add_parser("plan", help="plan a multi-vehicle capture mission")
    p.add_argument("scene", nargs="?", default=None,
                   help="built-in scene name or mesh path (default: the config's scene)")
    p.add_argument("-c", "--config", default=None, help="reconfleet config (YAML)")
    p.add_argument("--uavs", type=int, default=None, help="number of vehicles (1-9)")
    p.add_argument("--seed", type=int, default=None, help="random seed (default: config's)")
    p.add_argument("-o", "--output", required=True, help="plan file to write")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.add_argument("--battery", type=float, default=None, metavar="WH",
                   help="split into sorties for this battery capacity (Wh; planner.battery)")
    p.add_argument("--reserve", type=float, default=None, metavar="PCT",
                   help="battery reserve never planned (%%, default: config's)")
    p.add_argument("--swap", type=float, default=None, metavar="S",
                   help="ground time between sorties (s, default: config's)")
    p.add_argument("--preset", choices=tuple(PRESETS), default="default",
                   help="parameter preset over the config's (paper: the paper's values)")
    p.set_defaults(func=cmd_plan)

    e = sub.add_parser("evaluate", help="recompute a plan's metrics and check it")
    e.add_argument("plan")
    e.add_argument("--json", action="store_true", help="print the metrics as JSON")
    e.set_defaults(func=cmd_evaluate)

    s = sub.add_parser("show", help="draw a plan (top and 3D views) to a PNG")
    s.add_argument("plan")
    s.add_argument("-o", "--output", required=True)
    s.set_defaults(func=cmd_show)

    x = sub.add_parser("export", help="export a plan for QGroundControl or GIS tools")
    x.add_argument("plan")
    x.add_argument("--format", choices=("qgc", "geojson"), required=True)
    x.add_argument("-o", "--output", required=True, help="output directory")
    x.set_defaults(func=cmd_export)

    b = sub.add_parser("baseline", help="plan a comparison mission (oblique photography, TSP)")
    b.add_argument("kind", choices=("oblique", "tsp"))
    b.add_argument("scene")
    b.add_argument("-c", "--config", default=None)
    b.add_argument("--uavs", type=int, default=None)
    b.add_argument("-o", "--output", required=True)
    b.add_argument("--preset", choices=tuple(PRESETS), default="default")
    b.set_defaults(func=cmd_baseline)


def _setup(scene_arg: str | None, config: str | None, uavs: int | None) -> tuple[Any, ...]:
    from daemon.config import load_config
    from planner.errors import PlanningError
    from planner.scene import resolve_scene

    cfg = load_config(config)
    source = scene_arg if scene_arg is not None else cfg.scene.source
    scene = resolve_scene(source, cfg.scene.origin, cfg.scene.ground_z_m,
                          cfg.planner.scene_limits)
    n = uavs if uavs is not None else len(cfg.fleet.vehicles)
    if not 1 <= n <= 9:
        raise PlanningError(f"--uavs must be 1 to 9, got {n}")
    launch = None
    vs = cfg.fleet.vehicles
    if len(vs) >= n and all(v.launch_enu_m is not None for v in vs[:n]):
        launch = np.array([v.launch_enu_m for v in vs[:n]], dtype=np.float64)
    ids = [v.id for v in vs[:n]] if len(vs) >= n else None
    return cfg, scene, n, launch, ids


def cmd_plan(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    from planner.io import write_plan
    from planner.mission import plan_mission

    cfg, scene, n, launch, ids = _setup(args.scene, args.config, args.uavs)
    params = with_preset(cfg.planner, args.preset)
    bat = {k: v for k, v in (("capacity_wh", args.battery), ("reserve_pct", args.reserve),
                             ("swap_s", args.swap)) if v is not None}
    if bat:
        from planner.params import BatteryParams

        params = params.model_copy(update={"battery": BatteryParams.model_validate(
            {**params.battery.model_dump(), **bat})})
    target = params.recon.target_fraction
    console = Console(file=sys.stderr)
    with Progress(TextColumn("[bold]planning[/] {task.description}"), BarColumn(),
                  TextColumn("coverage {task.fields[cov]:.1%} / {task.fields[target]:.0%}"),
                  TextColumn("{task.fields[views]} views"), TimeElapsedColumn(),
                  console=console, disable=args.quiet, transient=False) as bar:
        task = bar.add_task(scene.name, total=target, cov=0.0, target=target, views=0)

        def progress(d: dict[str, Any]) -> None:
            bar.update(task, completed=min(d["coverage"], target), cov=d["coverage"],
                       views=d["n_views"], description=f"{scene.name} round {d['round']}")

        plan = plan_mission(scene, params, n, launch, args.seed, progress, vehicle_ids=ids)
    write_plan(plan, args.output)
    m = plan.metrics
    print(f"wrote {args.output}: {n} vehicles, {m['n_views']} views, coverage "
          f"{m['coverage']:.1%}, max mission time {m['max_time_s']:.0f} s, planned in "
          f"{m['planning_time_s']:.1f} s ({m['stop_reason']})")
    if "sorties" in m:
        sm = m["sorties"]
        print(f"  {sm['n']} sortie(s) for {sm['capacity_wh']:g} Wh ({sm['usable_wh']:.1f} Wh "
              f"usable): longest {max(sm['duration_s']):.0f} s, at most "
              f"{max(sm['energy_wh_max']):.1f} Wh, mission {sm['total_time_s']:.0f} s with "
              "swaps")
    done = plan.completion
    if done is not None and not done.complete:
        console.print(f"[bold red]plan {done.describe()}[/]: `fly` and `start` refuse it "
                      "unless --accept-incomplete / {\"accept_incomplete\": true}")
        return EXIT_INCOMPLETE
    return 0


def _fmt(k: str, v: Any) -> str:
    if isinstance(v, float):
        return f"{v:.1%}" if k.startswith("coverage") or "fraction" in k else f"{v:.3f}"
    if isinstance(v, list):
        return " ".join(_fmt(k, x) for x in v)
    return str(v)


_PER_VEHICLE = ("time_per_vehicle_s", "photos_per_vehicle", "energy_wh_per_vehicle",
                "battery_fraction_per_vehicle")


def cmd_evaluate(args: argparse.Namespace) -> int:
    from planner.io import read_plan
    from planner.yardstick import evaluate_plan

    plan = read_plan(args.plan)
    m = evaluate_plan(plan, yardstick=True)
    keys = (*METRIC_KEYS, *YARDSTICK_KEYS, *_PER_VEHICLE)
    rec = plan.completion_status()
    target = plan.planner_params().recon.target_fraction
    complete = {"complete": bool(m["coverage"] >= target), "coverage": m["coverage"],
                "target": target, "record": None if rec is None else rec.to_dict()}
    if args.json:
        print(json.dumps({**{k: m[k] for k in keys}, "valid": m["valid"],
                          "reasons": m["reasons"], "completion": complete}, indent=1))
    else:
        print("coverage/mean_h: the planner's samples; coverage_h8/12/16, mean_h_holdout: "
              "held-out samples (planner.yardstick.holdout)")
        for k in keys:
            print(f"{k:28s} {_fmt(k, m[k])}")
        print(f"{'valid':28s} {m['valid']}")
        for r in m["reasons"]:
            print(f"  invalid: {r}")
        print(f"{'complete':28s} {complete['complete']} (coverage {m['coverage']:.1%}, target "
              f"{target:.0%})")
        if rec is not None:
            print(f"  plan file: {rec.describe()}")
    return 0 if m["valid"] else 1


def cmd_show(args: argparse.Namespace) -> int:
    from daemon.reports.fig_plan import render_plan
    from planner.io import read_plan
    from planner.yardstick import scene_of_plan

    plan = read_plan(args.plan)
    scene = scene_of_plan(plan, plan.planner_params())
    render_plan(plan, scene, args.output)
    print(f"wrote {args.output}")
    return 0


def cmd_export(args: argparse.Namespace) -> int:
    from planner.io import export_plan, read_plan

    plan = read_plan(args.plan)
    for p in export_plan(plan, args.format, args.output):
        print(f"wrote {p}")
    return 0


def cmd_baseline(args: argparse.Namespace) -> int:
    from planner.baselines import oblique_plan, tsp_plan
    from planner.io import write_plan

    cfg, scene, n, launch, _ = _setup(args.scene, args.config, args.uavs)
    fn = oblique_plan if args.kind == "oblique" else tsp_plan
    plan = fn(scene, with_preset(cfg.planner, args.preset), n, launch)
    write_plan(plan, args.output)
    m = plan.metrics
    print(f"wrote {args.output}: {args.kind} baseline, {n} vehicles, {m['n_views']} views, "
          f"coverage {m['coverage']:.1%}, max mission time {m['max_time_s']:.0f} s"
          + ("" if m["valid"] else f" (INVALID: {'; '.join(m['reasons'][:3])})"))
    return 0
