"""Which stereo pair made each dense point, and what those pairs share (issue 15 part 4).

Re-runs the sparse and dense stages of one finished ``bench_reconstruct.py`` output directory
(its rendered photos, ``poses.json`` and the parameters in ``scores.json``) with the dense
stage's provenance (``DenseResult.pair_index``), then per stereo pair: its points' median
signed offset along their true face's normal (+ in front of the surface), the pair's geometry,
and the adjusted poses' error against the true (plan) poses of its two photos. With ``--true-poses``
the dense stage runs a second time on the true poses: what is left is not pose error.

    python bench/recon_provenance.py PLAN.json OUT_DIR WORK_DIR [--true-poses]

Writes ``WORK_DIR/pairs.json`` (one row per pair) and ``WORK_DIR/points.npz`` (per scored point:
signed offset, surface class, main pair), and prints the summary. Diagnosis only: reads the
output directory, writes under ``WORK_DIR``.
"""

from __future__ import annotations

import argparse
import json
import logging
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import trimesh
from scipy.stats import spearmanr

sys.path.insert(0, str(Path(__file__).resolve().parent))
from recon_surfaces import face_class

from daemon.reconstruct import (
    DenseResult,
    ReconstructParams,
    Renderer,
    SurfaceDistance,
    View,
    building_ids,
    intrinsics_for,
    load_source,
    overlap_matrix,
    run_dense,
    run_sparse,
    select_pairs,
)
from daemon.reconstruct.score import _ground_to_building


def _true_pose(v: View) -> np.ndarray:
    return np.hstack([v.rotation_cam_from_world(), v.translation_cam_from_world()[:, None]])


def _pose_error(m: np.ndarray, v: View) -> tuple[float, float]:
    """(centre error m, rotation error deg) of the adjusted pose ``m`` against the plan's."""
    r = m[:, :3]
    c = -r.T @ m[:, 3]
    rt = v.rotation_cam_from_world()
    cos = (np.trace(r @ rt.T) - 1.0) / 2.0
    return float(np.linalg.norm(c - v.pos_enu)), math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def _signed(scene: Any, pts: np.ndarray, buildings: list[int], margin_m: float
            ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mask of the points on ``buildings``, their signed offset m, their surface class)."""
    fb = building_ids(scene)
    _err, face = SurfaceDistance(scene.mesh).query(pts)
    pb = _ground_to_building(pts, fb[face], fb, scene, margin_m)
    m = np.isin(pb, buildings)
    face = face[m]
    nn = np.asarray(scene.mesh.face_normals)[face]
    v0 = np.asarray(scene.mesh.vertices)[np.asarray(scene.mesh.faces)[face][:, 0]]
    return m, np.einsum("ij,ij->i", pts[m] - v0, nn), face_class(scene, face, fb)


def _per_pair(res: DenseResult, signed: np.ndarray, cls: np.ndarray, main: np.ndarray,
              views: dict[str, View], poses: dict[str, np.ndarray]) -> list[dict[str, Any]]:
    rows = []
    for k, (a, b) in enumerate(res.pairs):
        sel = main == k
        va, vb = views[a], views[b]
        ea, ra = _pose_error(poses[a], va)
        eb, rb = _pose_error(poses[b], vb)
        axa, axb = va.rotation_cam_from_world()[2], vb.rotation_cam_from_world()[2]
        walls = sel & (cls != "ground") & (cls != "up")
        ground = sel & (cls == "ground")
        rows.append({
            "pair": k, "a": a, "b": b, "n": int(sel.sum()), "n_wall": int(walls.sum()),
            "n_ground": int(ground.sum()),
            "off_wall_m": float(np.median(signed[walls])) if walls.any() else None,
            "off_ground_m": float(np.median(signed[ground])) if ground.any() else None,
            "off_all_m": float(np.median(signed[sel])) if sel.any() else None,
            "base_m": float(np.linalg.norm(va.pos_enu - vb.pos_enu)),
            "axis_deg": math.degrees(math.acos(float(np.clip(axa @ axb, -1, 1)))),
            "pitch_a_deg": math.degrees(va.pitch_rad), "pitch_b_deg": math.degrees(vb.pitch_rad),
            "pos_err_a_m": ea, "pos_err_b_m": eb, "rot_err_a_deg": ra, "rot_err_b_deg": rb,
        })
    return rows


def _summary(tag: str, rows: list[dict[str, Any]], signed: np.ndarray, cls: np.ndarray) -> None:
    walls = (cls != "ground") & (cls != "up")
    print(f"[{tag}] points {len(signed)}: median offset walls {np.median(signed[walls]) * 100:+.1f}"
          f" cm, ground {np.median(signed[cls == 'ground']) * 100:+.1f} cm, roof "
          f"{np.median(signed[cls == 'up']) * 100:+.1f} cm")
    for c in sorted(set(cls.tolist())):
        print(f"   {c:8s} {np.median(signed[cls == c]) * 100:+.1f} cm  [{int((cls == c).sum())}]")
    for key in ("off_wall_m", "off_ground_m"):
        rr = [r for r in rows if r[key] is not None and r["n_wall" if "wall" in key else
                                                         "n_ground"] >= 50]
        if len(rr) < 5:
            continue
        y = np.array([r[key] for r in rr])
        w = np.array([r["n_wall" if "wall" in key else "n_ground"] for r in rr])
        print(f"   {key}: {len(rr)} pairs with >= 50 points; per-pair median "
              f"{np.median(y) * 100:+.1f}"
              f" cm, p10 / p90 {np.percentile(y, 10)*100:+.1f} / {np.percentile(y, 90)*100:+.1f};"
              f" share of points in pairs with offset > +5 cm {w[y > 0.05].sum() / w.sum():.2f}")
        feats = {
            "pos err (max of the two) m": [max(r["pos_err_a_m"], r["pos_err_b_m"]) for r in rr],
            "rot err (max) deg": [max(r["rot_err_a_deg"], r["rot_err_b_deg"]) for r in rr],
            "baseline m": [r["base_m"] for r in rr],
            "axis angle deg": [r["axis_deg"] for r in rr],
            "mean pitch deg": [(r["pitch_a_deg"] + r["pitch_b_deg"]) / 2 for r in rr],
            "|pitch diff| deg": [abs(r["pitch_a_deg"] - r["pitch_b_deg"]) for r in rr],
        }
        for name, x in feats.items():
            rho = spearmanr(np.asarray(x), y).statistic
            print(f"      spearman vs {name:28s} {rho:+.2f}  (median {np.median(x):.3f})")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("plan")
    ap.add_argument("out_dir", type=Path)
    ap.add_argument("work_dir", type=Path)
    ap.add_argument("--buildings", default="12,17")
    ap.add_argument("--true-poses", action="store_true")
    a = ap.parse_args()
    logging.basicConfig(level=logging.INFO, format="%(name)s: %(message)s")
    a.work_dir.mkdir(parents=True, exist_ok=True)
    summary = json.loads((a.out_dir / "scores.json").read_text())
    params = ReconstructParams.model_validate(summary["params"])
    scene, plan_views, camera, _ = load_source(a.plan)
    by_name = {v.name: v for v in plan_views}
    views = [by_name[p["name"]] for p in json.loads((a.out_dir / "poses.json").read_text())]
    vmap = {v.name: v for v in views}
    intr = intrinsics_for(camera, params.render.scale)
    gsd_m = intr.gsd_m(camera.d_max_m)
    image_dir = a.out_dir / "images"
    ren = Renderer(scene.mesh, params.render)
    overlap = overlap_matrix(views, intr, [ren.depth(v, intr) for v in views],
                             params.sparse.overlap_grid)
    pairs = select_pairs(overlap, params.sparse.pair_min_overlap, params.sparse.pair_max_per_image)
    sparse = run_sparse(views, intr, image_dir, a.work_dir / "colmap", pairs, params.sparse)
    print(f"sparse: {len(sparse.points)} points, registration RMS {sparse.registration_rms_m:.4f}"
          f" m (run: {summary['n_sparse_points']}, {summary['registration_rms_m']:.4f})")
    errs = np.array([_pose_error(m, vmap[n]) for n, m in sparse.cam_from_world.items()])
    print(f"adjusted vs plan poses, {len(errs)} photos: centre median / p95 / max "
          f"{np.median(errs[:, 0])*100:.1f} / {np.percentile(errs[:, 0], 95)*100:.1f} / "
          f"{errs[:, 0].max()*100:.1f} cm, rotation {np.median(errs[:, 1]):.3f} / "
          f"{np.percentile(errs[:, 1], 95):.3f} / {errs[:, 1].max():.3f} deg")
    runs = [("adjusted", sparse.cam_from_world)]
    if a.true_poses:
        runs.append(("true", {n: _true_pose(vmap[n]) for n in sparse.cam_from_world}))
    blds = [int(x) for x in a.buildings.split(",")]
    ply = np.asarray(trimesh.load(a.out_dir / "dense.ply").vertices, dtype=np.float64)
    for tag, poses in runs:
        res = run_dense(views, intr, image_dir, poses, overlap, sparse.points, gsd_m,
                        params.dense)
        same = (len(res.points) == len(ply) and
                bool(np.array_equal(res.points.astype("<f4").astype(np.float64), ply)))
        print(f"[{tag}] dense: {len(res.points)} points, {res.n_pairs} pairs; identical to the"
              f" run's dense.ply: {same}")
        m, signed, cls = _signed(scene, res.points, blds, params.score.ground_margin_m)
        main_pair = res.pair_index[m]
        rows = _per_pair(res, signed, cls, main_pair, vmap, poses if tag == "adjusted"
                         else sparse.cam_from_world)
        (a.work_dir / f"pairs_{tag}.json").write_text(json.dumps(rows, indent=1))
        np.savez(a.work_dir / f"points_{tag}.npz", signed=signed, cls=cls, pair=main_pair,
                 pts=res.points[m])
        _summary(tag, rows, signed, cls)


if __name__ == "__main__":
    main()
