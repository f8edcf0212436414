"""Where a reconstruction's Error 95 tail comes from (issue 15, docs/benchmarks.md h-e95): the
scored dense points against the geometry of the photos that see them.

The bench's own scored points (daemon.reconstruct.score: the same subsample of the dense cloud,
the same point-to-surface error, the points assigned to the ``--buildings``) with their surface
(recon_surfaces.face_class) and signed offset along the true face's normal; for each, the photos
of the bench's subset (the run's ``images/index.json``) that have it in the image and unoccluded
(the renderer's first hit no nearer than the point less its own error: a point off the surface
is judged by the surface it belongs to), and the candidate stereo pairs among them under the
dense stage's rules (DenseParams: baseline / depth within min..max_base_depth_ratio, optical
axes within max_view_angle_deg; depth here the point's distance) with the best candidate's
predicted depth error per pixel of disparity (pair_quality.depth_error_per_px_m). The dense
stage writes no per-point pair, so these are the points' geometry, not the pair that made them.

Printed: the share over ``--tail`` and its split by surface; Error 95 by the best candidate's
predicted error, by the most frontal photo's incidence, per surface; medians per surface; the
median signed offset per surface.

  .venv/bin/python bench/recon_tail.py --plan PLAN.json --out OUT --buildings 12,17 \
      [--scale 0.08] [--tail 0.30] [--json-out F]
"""

from __future__ import annotations

import argparse
import itertools
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

sys.path.insert(0, str(Path(__file__).resolve().parent))
from recon_surfaces import face_class  # bench/ is on sys.path: the script directory

from daemon.reconstruct import (
    ReconstructParams,
    Renderer,
    ScoreParams,
    SurfaceDistance,
    building_ids,
    intrinsics_for,
    load_source,
)
from daemon.reconstruct.score import _ground_to_building

PRED_EDGES_M = (0.0, 0.2, 0.3, 0.5, 5.0)
INC_EDGES_DEG = (0.0, 20.0, 40.0, 90.0)


def point_geometry(plan: Path, out: Path, only: set[int], scale: float) -> dict[str, Any]:
    """Per scored point: err (m), cls, offset_m, min_inc_deg, dmin_m, pred_m (NaN: no pair)."""
    scene, views, camera, _ = load_source(plan)
    p = ReconstructParams()
    dp, sp = p.dense, ScoreParams()
    intr = intrinsics_for(camera, scale)
    k = intr.matrix()
    names = set(json.loads((out / "images" / "index.json").read_text()))
    sub = [v for v in views if v.name in names]
    pts = np.asarray(trimesh.load(str(out / "dense.ply")).vertices, dtype=np.float64)
    if len(pts) > sp.max_error_points:  # the bench's subsample (daemon.reconstruct.score)
        rng = np.random.default_rng(sp.sample_seed)
        pts = pts[np.sort(rng.choice(len(pts), sp.max_error_points, replace=False))]
    fb = building_ids(scene)
    err, face = SurfaceDistance(scene.mesh).query(pts)
    m = np.isin(_ground_to_building(pts, fb[face], fb, scene, sp.ground_margin_m), sorted(only))
    pts, err, face = pts[m], err[m], face[m]
    nrm = np.asarray(scene.mesh.face_normals)[face]
    v0 = np.asarray(scene.mesh.vertices)[np.asarray(scene.mesh.faces)[face][:, 0]]
    ren = Renderer(scene.mesh)
    dist = np.full((len(sub), len(pts)), np.nan)
    inc = np.full((len(sub), len(pts)), np.nan)
    for a, v in enumerate(sub):
        pc = (pts - v.pos_enu) @ v.rotation_cam_from_world().T
        front = pc[:, 2] > 0.1
        uv = pc @ k.T
        uv = uv[:, :2] / np.where(front, uv[:, 2], 1.0)[:, None]
        idx = np.flatnonzero(front & (uv[:, 0] >= 0) & (uv[:, 0] < intr.width_px)
                             & (uv[:, 1] >= 0) & (uv[:, 1] < intr.height_px))
        if idx.size == 0:
            continue
        vec = pts[idx] - v.pos_enu
        d = np.linalg.norm(vec, axis=1)
        _, t = ren.first_hits(np.ascontiguousarray(np.broadcast_to(v.pos_enu, vec.shape)),
                              vec / d[:, None])
        j = np.isfinite(t) & (t >= d - 0.3 - err[idx])
        dist[a, idx[j]] = d[j]
        cos = np.abs(np.einsum("ij,ij->i", vec[j] / d[j, None], nrm[idx[j]]))
        inc[a, idx[j]] = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
    pos = np.array([v.pos_enu for v in sub])
    axis = np.array([v.rotation_cam_from_world()[2] for v in sub])
    cos_axes = math.cos(math.radians(dp.max_view_angle_deg))
    pred = np.full(len(pts), np.nan)
    for q in range(len(pts)):
        s = np.flatnonzero(np.isfinite(dist[:, q]))
        if s.size < 2:
            continue
        ratio = np.linalg.norm(pos[s][:, None] - pos[s][None], axis=2) / dist[s, q][:, None]
        ok = np.triu((ratio >= dp.min_base_depth_ratio) & (ratio <= dp.max_base_depth_ratio)
                     & (axis[s] @ axis[s].T >= cos_axes), 1)
        ii, jj = np.nonzero(ok)
        if ii.size == 0:
            continue
        r1, r2 = pos[s][ii] - pts[q], pos[s][jj] - pts[q]
        l1, l2 = np.linalg.norm(r1, axis=1), np.linalg.norm(r2, axis=1)
        sin = np.sin(np.arccos(np.clip(np.einsum("ij,ij->i", r1, r2) / (l1 * l2), -1, 1)))
        pred[q] = float(np.min(np.maximum(l1, l2) / intr.focal_px / np.maximum(sin, 1e-6)))
    seen = np.isfinite(dist)
    return {"err": err, "cls": face_class(scene, face, fb),
            "offset_m": np.einsum("ij,ij->i", pts - v0, nrm), "pred_m": pred,
            "min_inc_deg": np.where(seen.any(0), np.nanmin(np.where(seen, inc, np.inf), 0),
                                    np.nan),
            "dmin_m": np.where(seen.any(0), np.nanmin(np.where(seen, dist, np.inf), 0), np.nan)}


def _e95(e: np.ndarray) -> float | None:
    return float(np.percentile(e, 95)) if e.size >= 20 else None


def summary(g: dict[str, Any], tail_m: float) -> dict[str, Any]:
    """The printed figures (module docstring) as a dict."""
    err, cls = g["err"], np.asarray(g["cls"]).astype(str)
    tail = err > tail_m
    out: dict[str, Any] = {"n_points": int(err.size), "error_95_m": _e95(err),
                           "tail_share": float(tail.mean()), "surfaces": {}}
    for c in sorted(set(cls.tolist())):
        m = cls == c
        out["surfaces"][c] = {
            "n": int(m.sum()), "error_95_m": _e95(err[m]),
            "share_of_tail": float(tail[m].sum() / max(int(tail.sum()), 1)),
            "median_offset_m": float(np.median(g["offset_m"][m])),
            "median_dmin_m": float(np.nanmedian(g["dmin_m"][m])),
            "median_pred_m": float(np.nanmedian(g["pred_m"][m])),
            "e95_by_pred": _binned(err[m], g["pred_m"][m], PRED_EDGES_M)}
    out["e95_by_pred"] = _binned(err, g["pred_m"], PRED_EDGES_M)
    out["e95_by_min_inc"] = _binned(err, g["min_inc_deg"], INC_EDGES_DEG)
    return out


def _binned(err: np.ndarray, x: np.ndarray, edges: tuple[float, ...]) -> list[Any]:
    rows = []
    for lo, hi in itertools.pairwise(edges):
        m = (x >= lo) & (x < hi)
        rows.append([lo, hi, int(m.sum()), _e95(err[m])])
    return rows


def _cm(x: float | None) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True, help="the bench's output directory")
    ap.add_argument("--buildings", required=True, help="comma-separated building ids")
    ap.add_argument("--scale", type=float, default=0.08)
    ap.add_argument("--tail", type=float, default=0.30, help="metres")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args(argv)
    g = point_geometry(a.plan, a.out, {int(b) for b in a.buildings.split(",")}, a.scale)
    s = summary(g, a.tail)
    print(f"{a.plan.name}: {s['n_points']} points, Error 95 {_cm(s['error_95_m'])} cm, "
          f"{100 * s['tail_share']:.1f} % over {100 * a.tail:.0f} cm")
    print("| surface | points | Error 95 (cm) | share of the tail | median offset (cm) | "
          "median nearest photo (m) | median best pair's error per px (cm) |")
    for c, r in s["surfaces"].items():
        print(f"| {c} | {r['n']} | {_cm(r['error_95_m'])} | {100 * r['share_of_tail']:.0f} % | "
              f"{100 * r['median_offset_m']:+.1f} | {r['median_dmin_m']:.1f} | "
              f"{100 * r['median_pred_m']:.0f} |")
    for key, unit in (("e95_by_pred", "m per px"), ("e95_by_min_inc", "deg")):
        print(f"Error 95 by {key[7:]} ({unit}): " + "  ".join(
            f"{lo:g}-{hi:g}: {_cm(e)} ({n})" for lo, hi, n, e in s[key]))
    if a.json_out is not None:
        a.json_out.write_text(json.dumps(s, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
