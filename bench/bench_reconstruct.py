"""Reconstruction quality of plans: ours vs the oblique and TSP baselines (issue 15).

For each scene and method: the plan (made with ``reconfleet plan`` / ``reconfleet baseline`` when
its file is not in ``--plans-dir``), then the same loop for all (daemon.reconstruct): render the
photos at ``--scale``, COLMAP sparse with the known poses, OpenCV dense, scores against the true
mesh. ``--buildings`` restricts every method the same way (those buildings scored, the photos
that see them reconstructed; daemon.reconstruct.subset). Prints a markdown table (Error 90 / 95,
Completeness at the three thresholds, photos, points, wall time and peak memory per stage) and
writes the rows as JSON.

Example (what docs/benchmarks.md reports):
  nice -n 10 .venv/bin/python bench/bench_reconstruct.py --scene demo --buildings 3 \
      --scale 0.08 --plans-dir /tmp/plans --out /tmp/recon-bench

Ours' plan made with a preset or parameter overrides (the baselines keep their defaults):
``--ours-preset photo-economy --ours-set recon.group_stop=true --ours-tag econ-gs`` plans with
``reconfleet plan --preset photo-economy -c CONFIG`` (CONFIG written beside the plan, holding the
overrides), names the plan ``SCENE_ours-econ-gs.json``, the output ``SCENE_ours-econ-gs`` and the
row's method ``ours-econ-gs``; a cached plan of that name made with other values of those
parameters is refused.
"""

from __future__ import annotations

import argparse
import json
import logging
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from daemon.reconstruct import (
    ReconstructParams,
    RenderParams,
    SparseParams,
    completeness_figure,
    error_figure,
    intrinsics_for,
    load_source,
    reconstruct,
    views_seeing,
)
from planner.presets import PRESETS

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_plan import parse_sets  # bench/ is on sys.path: the script directory

METHODS = ("ours", "oblique", "tsp")


class PlanOptions:
    """How ours' plan is made: a ``reconfleet plan --preset`` and ``MODEL.FIELD`` overrides
    (``{model: {field: value}}``, bench_plan.parse_sets' form) under a ``tag`` naming its files.
    The default (no preset, no overrides, no tag) is the plain ``reconfleet plan``."""

    def __init__(self, preset: str = "default",
                 sets: dict[str, dict[str, Any]] | None = None, tag: str = "") -> None:
        self.preset, self.sets, self.tag = preset, sets or {}, tag
        if (preset != "default" or self.sets) and not tag:
            raise ValueError("a preset or overrides of ours' plan need a tag (--ours-tag) to "
                             "keep its plan and output apart from the default's")
        from planner.presets import PRESETS

        both = [f"{m}.{f}" for m, fs in self.sets.items() for f in fs
                if f in PRESETS[preset].get(m, {})]
        if both:
            raise ValueError(f"{', '.join(both)}: set by the preset {preset!r}, which the CLI "
                             "applies over the config, so the override would be ignored")

    def label(self, method: str) -> str:
        return f"{method}-{self.tag}" if method == "ours" and self.tag else method

    def expected(self) -> dict[str, dict[str, Any]]:
        """The parameters this plan must have been made with: the overrides' and the preset's
        fields (disjoint)."""
        from planner.presets import PRESETS

        out = {m: dict(f) for m, f in self.sets.items()}
        for m, f in PRESETS[self.preset].items():
            out.setdefault(m, {}).update(f)
        return out


def plan_command(scene: str, method: str, path: Path, opts: PlanOptions) -> list[str]:
    """The CLI command that writes ``method``'s plan of ``scene`` to ``path``; for ours with
    overrides it writes their config to ``path`` with the suffix ``.yaml``."""
    cmd = [sys.executable, "-m", "daemon.cli"]
    if method != "ours":
        return [*cmd, "baseline", method, scene, "-o", str(path)]
    cmd += ["plan", scene, "--quiet", "-o", str(path)]
    if opts.preset != "default":
        cmd += ["--preset", opts.preset]
    if opts.sets:
        cfg = path.with_suffix(".yaml")
        cfg.write_text(yaml.safe_dump({"planner": opts.sets}, sort_keys=True))
        cmd += ["-c", str(cfg)]
    return cmd


def check_plan_params(path: Path, method: str, opts: PlanOptions) -> None:
    """ValueError if the plan file at ``path`` was not made with ``opts``' parameter values."""
    if method != "ours":
        return
    params = json.loads(path.read_text())["params"]
    for model, fields in opts.expected().items():
        for fld, want in fields.items():
            got = params.get(model, {}).get(fld)
            if got != want:
                raise ValueError(f"{path}: {model}.{fld} is {got!r}, this run asks for {want!r}; "
                                 "remove the file or choose another --ours-tag")


def ensure_plan(scene: str, method: str, plans_dir: Path,
                opts: PlanOptions | None = None) -> Path:
    opts = opts or PlanOptions()
    path = plans_dir / f"{scene}_{opts.label(method)}.json"
    if not path.is_file():
        plans_dir.mkdir(parents=True, exist_ok=True)
        subprocess.run(plan_command(scene, method, path, opts), check=True)
    check_plan_params(path, method, opts)
    return path


def run_one(scene_name: str, method: str, plan: Path, out: Path, params: ReconstructParams,
            only: set[int] | None, min_share: float) -> dict[str, Any]:
    scene, views, camera, _ = load_source(plan)
    n_plan = len(views)
    t0, cpu0 = time.perf_counter(), time.process_time()
    if only is not None:
        views = views_seeing(scene, views, only, intrinsics_for(camera, params.render.scale),
                             min_share, params.score)
    select_s, select_cpu_s = time.perf_counter() - t0, time.process_time() - cpu0
    res = reconstruct(scene, views, out, params, camera, only)
    title = f"{scene_name} {method}"
    error_figure(res.evaluation, out / "error.png", title)
    completeness_figure(res.evaluation, out / "completeness.png", title)
    o = res.evaluation.scores.overall
    return {"scene": scene_name, "method": method, "photos_plan": n_plan,
            "photos_used": len(views), "select_s": round(select_s, 1),
            "select_cpu_s": round(select_cpu_s, 1),
            "thresholds_m": list(res.evaluation.scores.thresholds_m), "overall": o,
            "sparse_overall": res.sparse_evaluation.scores.overall,
            "n_sparse": res.summary["n_sparse_points"], "n_dense": res.summary["n_dense_points"],
            "stages": res.summary["stages"], "registration_rms_m":
                res.summary["registration_rms_m"]}


def table(rows: list[dict[str, Any]]) -> str:
    if not rows:
        return ""
    thr = rows[0]["thresholds_m"]
    head = ("| scene | method | photos (used / plan) | sparse / dense points "
            "| error 90 / 95 (cm) | "
            + " | ".join(f"C @ {t * 100:.1f} cm" for t in thr)
            + " | render / pairs / sparse / dense / score: wall (CPU) s | peak RSS (MiB) |")
    sep = "|" + "---|" * (head.count("|") - 1)
    lines = [head, sep]
    for r in rows:
        o, st = r["overall"], r["stages"]
        comp = " | ".join(f"{o[f'completeness_{t:.3f}']:.1%}" for t in thr)
        times = " / ".join(f"{st.get(k, {}).get('wall_s', 0.0):.0f} "
                           f"({st.get(k, {}).get('cpu_s', 0.0):.0f})"
                           for k in ("render", "pairs", "sparse", "dense", "score"))
        peak = max(s["peak_rss_mib"] for s in st.values())
        lines.append(f"| {r['scene']} | {r['method']} | {r['photos_used']} / {r['photos_plan']} "
                     f"| {r['n_sparse']} / {r['n_dense']} | {o['error_90_m'] * 100:.1f} / "
                     f"{o['error_95_m'] * 100:.1f} | {comp} | {times} | {peak:.0f} |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scene", default="demo")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--buildings", default=None, help="comma-separated building ids")
    ap.add_argument("--min-share", type=float, default=0.05)
    ap.add_argument("--scale", type=float, default=0.08)
    ap.add_argument("--max-features", type=int, default=2048)
    ap.add_argument("--plans-dir", type=Path, default=Path("bench-plans"))
    ap.add_argument("--out", type=Path, default=Path("bench-reconstruct"))
    ap.add_argument("--ours-preset", choices=tuple(PRESETS), default="default",
                    help="ours' plan made with this preset (reconfleet plan --preset)")
    ap.add_argument("--ours-set", action="append", default=[], metavar="MODEL.FIELD=VALUE",
                    help="override a planner parameter of ours' plan, e.g. "
                    "recon.group_stop=true (JSON value; repeatable)")
    ap.add_argument("--ours-tag", default="",
                    help="names ours' plan, output and row when --ours-preset / --ours-set "
                    "are given (required then)")
    args = ap.parse_args(argv)
    try:
        opts = PlanOptions(args.ours_preset, parse_sets(args.ours_set), args.ours_tag)
    except ValueError as err:
        ap.error(str(err))
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    base = ReconstructParams()
    params = ReconstructParams(
        render=RenderParams(**{**base.render.model_dump(), "scale": args.scale}),
        sparse=SparseParams(**{**base.sparse.model_dump(), "max_features": args.max_features}),
        dense=base.dense, score=base.score)
    only = None if not args.buildings else {int(b) for b in args.buildings.split(",")}
    rows = []
    for method in args.methods.split(","):
        plan = ensure_plan(args.scene, method, args.plans_dir, opts)
        label = opts.label(method)
        row = run_one(args.scene, label, plan, args.out / f"{args.scene}_{label}", params,
                      only, args.min_share)
        if method == "ours":
            row["plan_options"] = {"preset": opts.preset, "set": opts.sets}
        rows.append(row)
        rows_file = args.out / f"rows_{args.scene}_{args.methods.replace(',', '_')}.json"
        rows_file.write_text(json.dumps(rows, indent=1, default=float))
        print(table(rows[-1:]), flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
