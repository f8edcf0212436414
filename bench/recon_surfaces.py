"""Per-surface scores of a reconstruction bench output (issue 15; docs/benchmarks.md h-town15's
"per-surface" table, h-wall15): the bench's own scoring (daemon.reconstruct.score: the same true
samples, the same subsample of points, the same thresholds) split by the true surface's face:
roof, walls by facing (E / N / W / S, planner.recon.orientation_of with the group rule's
defaults), eaves, ground; per building too.

Completeness at the thresholds: of the true samples of that surface; Error 90 / 95: of the
reconstructed points whose nearest true face is on that surface. Ground samples and points are
assigned to the nearest building within the score's margin, as the bench does, so the
``--buildings`` subset sees the same ones.

  .venv/bin/python bench/recon_surfaces.py --plan PLAN.json --cloud OUT/dense.ply \
      --buildings 12,17 --thresholds 0.30,0.75,1.125 [--json-out F]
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

from daemon.reconstruct import GROUND, ScoreParams, SurfaceDistance, building_ids, load_source
from daemon.reconstruct.score import _ground_to_building
from planner.params import ReconParams, SamplingParams
from planner.recon import orientation_names, orientation_of
from planner.scene import sample_surface


def face_class(scene: Any, faces: np.ndarray, fb: np.ndarray) -> np.ndarray:
    """(n,) surface name of each face: 'ground' or the orientation class's name."""
    rp = ReconParams()
    names = np.array([*orientation_names(rp.group_wall_sectors), "ground"])
    o = orientation_of(np.asarray(scene.mesh.face_normals)[faces], rp.group_up_min_nz,
                       rp.group_wall_sectors)
    o[fb[faces] == GROUND] = len(names) - 1
    return np.asarray(names[o])


def surface_scores(plan: Path, cloud: Path, only: set[int], thr: list[float]
                   ) -> list[dict[str, Any]]:
    scene, _, _, _ = load_source(plan)
    sp = ScoreParams()
    pts = np.asarray(trimesh.load(str(cloud)).vertices, dtype=np.float64)
    fb = building_ids(scene)
    s = sample_surface(scene, SamplingParams(density_per_m2=sp.samples_per_m2,
                                             seed=sp.sample_seed,
                                             ground_margin_m=sp.ground_margin_m))
    t_build = _ground_to_building(s.points, fb[s.face_index], fb, scene, sp.ground_margin_m)
    t_cls = face_class(scene, np.asarray(s.face_index), fb)
    tdist, _ = cKDTree(pts).query(s.points, distance_upper_bound=max(thr) * 4)
    if len(pts) > sp.max_error_points:  # the bench's subsample (daemon.reconstruct.score)
        rng = np.random.default_rng(sp.sample_seed)
        sel = np.sort(rng.choice(len(pts), sp.max_error_points, replace=False))
    else:
        sel = np.arange(len(pts))
    err, face = SurfaceDistance(scene.mesh).query(pts[sel])
    p_build = _ground_to_building(pts[sel], fb[face], fb, scene, sp.ground_margin_m)
    p_cls = face_class(scene, face, fb)
    tm, pm = np.isin(t_build, sorted(only)), np.isin(p_build, sorted(only))
    rows = []
    for b in [None, *sorted(only)]:
        tb = tm if b is None else t_build == b
        pb = pm if b is None else p_build == b
        for c in [*orientation_names(ReconParams().group_wall_sectors), "ground"]:
            t_sel, p_sel = tb & (t_cls == c), pb & (p_cls == c)
            if not t_sel.any():
                continue
            e = err[p_sel]
            row: dict[str, Any] = {"building": b, "surface": c, "n_truth": int(t_sel.sum()),
                                   "n_points": int(e.size)}
            row.update({f"c_{t:.3f}": float((tdist[t_sel] <= t).mean()) for t in thr})
            row["error_90_m"] = float(np.percentile(e, 90)) if e.size else None
            row["error_95_m"] = float(np.percentile(e, 95)) if e.size else None
            rows.append(row)
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, required=True)
    ap.add_argument("--cloud", type=Path, required=True)
    ap.add_argument("--buildings", required=True, help="comma-separated building ids")
    ap.add_argument("--thresholds", default="0.30,0.75,1.125", help="metres, comma-separated")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args(argv)
    thr = [float(t) for t in a.thresholds.split(",")]
    rows = surface_scores(a.plan, a.cloud, {int(b) for b in a.buildings.split(",")}, thr)
    sys.stdout.write("| building | surface (true samples) | "
                     + " | ".join(f"C @ {t * 100:.0f} cm" for t in thr) + " | E90 / E95 (cm) |\n")
    for r in rows:
        e = ("-" if r["error_95_m"] is None
             else f"{r['error_90_m'] * 100:.1f} / {r['error_95_m'] * 100:.1f}")
        sys.stdout.write(f"| {r['building'] or 'all'} | {r['surface']} ({r['n_truth']}) | "
                         + " | ".join(f"{r[f'c_{t:.3f}']:.1%}" for t in thr) + f" | {e} |\n")
    if a.json_out is not None:
        a.json_out.write_text(json.dumps(rows, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
