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

METHODS = ("ours", "oblique", "tsp")


def ensure_plan(scene: str, method: str, plans_dir: Path) -> Path:
    path = plans_dir / f"{scene}_{method}.json"
    if path.is_file():
        return path
    plans_dir.mkdir(parents=True, exist_ok=True)
    cmd = [sys.executable, "-m", "daemon.cli"]
    cmd += (["plan", scene, "--quiet"] if method == "ours" else ["baseline", method, scene])
    subprocess.run([*cmd, "-o", str(path)], check=True)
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
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    base = ReconstructParams()
    params = ReconstructParams(
        render=RenderParams(**{**base.render.model_dump(), "scale": args.scale}),
        sparse=SparseParams(**{**base.sparse.model_dump(), "max_features": args.max_features}),
        dense=base.dense, score=base.score)
    only = None if not args.buildings else {int(b) for b in args.buildings.split(",")}
    rows = []
    for method in args.methods.split(","):
        plan = ensure_plan(args.scene, method, args.plans_dir)
        row = run_one(args.scene, method, plan, args.out / f"{args.scene}_{method}", params,
                      only, args.min_share)
        rows.append(row)
        rows_file = args.out / f"rows_{args.scene}_{args.methods.replace(',', '_')}.json"
        rows_file.write_text(json.dumps(rows, indent=1, default=float))
        print(table(rows[-1:]), flush=True)
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())
