"""Error 95 on the true surface that every compared method reconstructs (issue 15; a diagnostic,
not the paper's metric; docs/benchmarks.md h-demo15).

A method that leaves the hard parts of the surface out also leaves their points out of its Error
95: its tail is taken over what it reconstructs. This script scores several bench outputs of the
same scene with the bench's own scoring (daemon.reconstruct.score.evaluate: the same true
samples, the same subsample of points, the same point-to-surface error, the same ``--buildings``
subset), marks the true samples that *every* output reconstructs within ``--threshold``
(the *common* samples), and gives each output's Error 90 / 95 over its scored points whose
nearest true sample is common, beside the Error 95 over the rest and the bench's own figure.
Per surface class (recon_surfaces.face_class of the nearest true sample's face) too.

  .venv/bin/python bench/recon_common.py --plan PLAN.json --buildings 12,17 \
      --threshold 0.30 NAME=OUT_DIR NAME=OUT_DIR ... [--json-out F]

Each OUT_DIR is a finished bench_reconstruct.py output (``dense.ply``, ``scores.json``) of the
scene of PLAN (any of the compared plans: the scene is taken from it, as the bench does); the GSD
is read from ``scores.json`` and must be the same for every output.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.spatial import cKDTree

sys.path.insert(0, str(Path(__file__).resolve().parent))
from recon_surfaces import face_class  # bench/ is on sys.path: the script directory

from daemon.reconstruct import ScoreParams, building_ids, evaluate, load_source
from planner.params import SamplingParams
from planner.scene import sample_surface

MIN_POINTS = 20  # fewer scored points than this: no percentile reported


def _pct(e: np.ndarray, q: float) -> float | None:
    return float(np.percentile(e, q)) if e.size >= MIN_POINTS else None


def _cloud(path: Path) -> np.ndarray:
    ply: Any = trimesh.load(str(path))  # a PointCloud
    return np.asarray(ply.vertices, dtype=np.float64)


def common_scores(plan: Path, outs: dict[str, Path], only: set[int], threshold_m: float
                  ) -> dict[str, Any]:
    """The figures (module docstring) of the outputs ``outs`` (name -> directory)."""
    meta = {n: json.loads((d / "scores.json").read_text()) for n, d in outs.items()}
    scene = load_source(plan)[0]
    scenes = {m["scene"] for m in meta.values()}
    gsds = {m["gsd_at_d_max_m"] for m in meta.values()}
    if scenes != {scene.name} or len(gsds) != 1:
        raise ValueError(f"the outputs are not all of the plan's scene {scene.name!r} at one "
                         f"GSD: {sorted(scenes)}, {sorted(gsds)}")
    gsd_m = gsds.pop()
    sp = ScoreParams()
    evs = {n: evaluate(scene, _cloud(d / "dense.ply"), gsd_m, sp, only) for n, d in outs.items()}
    truth = next(iter(evs.values())).truth
    if any(len(e.truth.points) != len(truth.points)
           or not np.array_equal(e.truth.points, truth.points) for e in evs.values()):
        raise ValueError("the outputs' true samples differ (scoring parameters changed?)")
    covered = {n: e.truth_dist_m <= threshold_m for n, e in evs.items()}
    common = np.logical_and.reduce(list(covered.values()))
    # surface class of every true sample: the same sampling as truth_samples, then the subset
    fb = building_ids(scene)
    s = sample_surface(scene, SamplingParams(density_per_m2=sp.samples_per_m2,
                                             seed=sp.sample_seed,
                                             ground_margin_m=sp.ground_margin_m))
    tree_all = cKDTree(s.points)
    _, idx = tree_all.query(truth.points)
    t_cls = face_class(scene, np.asarray(s.face_index)[idx], fb)
    tree = cKDTree(truth.points)
    out: dict[str, Any] = {"threshold_m": threshold_m, "n_truth": len(truth.points),
                           "n_common": int(common.sum()), "surfaces": {}, "methods": {}}
    classes = sorted(set(t_cls.tolist()))
    for c in classes:
        m = t_cls == c
        out["surfaces"][c] = {"n_truth": int(m.sum()), "n_common": int((common & m).sum())}
    for n, e in evs.items():
        _, nn = tree.query(e.scored_points)
        on = common[nn]
        err = e.point_error_m
        row: dict[str, Any] = {
            "covered": float(covered[n].mean()), "n_points": int(err.size),
            "error_95_m": _pct(err, 95), "n_common_points": int(on.sum()),
            "common_error_90_m": _pct(err[on], 90), "common_error_95_m": _pct(err[on], 95),
            "rest_error_95_m": _pct(err[~on], 95), "surfaces": {}}
        for c in classes:
            m = t_cls[nn] == c
            row["surfaces"][c] = {"n": int((m & on).sum()), "error_95_m": _pct(err[m], 95),
                                  "common_error_95_m": _pct(err[m & on], 95)}
        out["methods"][n] = row
    return out


def _cm(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("outs", nargs="+", metavar="NAME=OUT_DIR")
    ap.add_argument("--plan", type=Path, required=True, help="a plan of the scene")
    ap.add_argument("--buildings", required=True, help="comma-separated building ids")
    ap.add_argument("--threshold", type=float, default=0.30, help="metres")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args(argv)
    outs: dict[str, Path] = {}
    for item in a.outs:
        name, sep, d = item.partition("=")
        if not sep or not name or not d:
            ap.error(f"{item!r}: expected NAME=OUT_DIR")
        outs[name] = Path(d)
    r = common_scores(a.plan, outs, {int(b) for b in a.buildings.split(",")}, a.threshold)
    print(f"common true samples (every output within {100 * a.threshold:.0f} cm): "
          f"{r['n_common']} of {r['n_truth']}; by surface: " + ", ".join(
              f"{c} {v['n_common']}/{v['n_truth']}" for c, v in r["surfaces"].items()))
    print("| method | C (own) | Error 95, bench (cm) | points on common samples | "
          "Error 90 / 95 there (cm) | Error 95 off them (cm) | "
          + " | ".join(f"{c} E95 all / common" for c in r["surfaces"]) + " |")
    for n, m in r["methods"].items():
        print(f"| {n} | {100 * m['covered']:.2f} % | {_cm(m['error_95_m'])} | "
              f"{m['n_common_points']} of {m['n_points']} | {_cm(m['common_error_90_m'])} / "
              f"{_cm(m['common_error_95_m'])} | {_cm(m['rest_error_95_m'])} | "
              + " | ".join(f"{_cm(s['error_95_m'])} / {_cm(s['common_error_95_m'])}"
                           for s in m["surfaces"].values()) + " |")
    if a.json_out is not None:
        a.json_out.write_text(json.dumps(r, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
