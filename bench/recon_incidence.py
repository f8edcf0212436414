"""Which incidence the dense stage measures well (issue 15, docs/benchmarks.md h-angle15):
completeness of a reconstruction's wall samples binned by the incidence of the photos that see
them.

The bench's true samples (daemon.reconstruct.score: same density, seed and ground margin) of the
``--buildings``' walls (recon_surfaces.face_class); for each, the incidence (angle between the
sample's normal and the ray to the camera) in every photo of the bench's subset
(daemon.reconstruct.views_seeing, the same ``--scale`` and share) that has it in the image and
unoccluded (the renderer's first hit at the sample); completeness at ``--threshold`` of the
samples whose k-th smallest incidence (k = 1, 2, 3: a stereo pair needs two photos) falls in
each 10-degree bin, and of the samples by the number of photos within each of several limits.

  .venv/bin/python bench/recon_incidence.py --plan PLAN.json --cloud OUT/dense.ply \
      --buildings 12,17 [--scale 0.08] [--threshold 0.30] [--json-out F]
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

from daemon.reconstruct import (
    ReconstructParams,
    Renderer,
    building_ids,
    intrinsics_for,
    load_source,
    views_seeing,
)
from daemon.reconstruct.score import _ground_to_building
from planner.params import SamplingParams
from planner.scene import sample_surface

BIN_DEG = 10
NO_VIEW_DEG = 90.0  # the incidence recorded for a photo that does not see the sample
LIMITS_DEG = (50, 55, 60, 65, 70)
COUNT_BINS = ((0, 1), (1, 2), (2, 3), (3, 5), (5, 8), (8, 10**6))
OCCLUSION_TOL_M = 0.05


def incidences(plan: Path, only: set[int], scale: float, min_share: float) -> tuple[
        np.ndarray, np.ndarray]:
    """(incidence (views, n) deg ascending per sample, the wall samples' points (n, 3))."""
    scene, views, camera, _ = load_source(plan)
    p = ReconstructParams()
    intr = intrinsics_for(camera, scale)
    sub = views_seeing(scene, views, only, intr, min_share, p.score)
    sp = p.score
    fb = building_ids(scene)
    s = sample_surface(scene, SamplingParams(density_per_m2=sp.samples_per_m2,
                                             seed=sp.sample_seed,
                                             ground_margin_m=sp.ground_margin_m))
    tb = _ground_to_building(s.points, fb[s.face_index], fb, scene, sp.ground_margin_m)
    cls = face_class(scene, np.asarray(s.face_index), fb).astype(str)
    m = np.isin(tb, sorted(only)) & np.char.startswith(cls, "wall")
    pts = np.asarray(s.points)[m]
    nrm = np.asarray(scene.mesh.face_normals)[np.asarray(s.face_index)[m]]
    ren, k = Renderer(scene.mesh), intr.matrix()
    out = np.full((len(sub), len(pts)), NO_VIEW_DEG)
    for i, v in enumerate(sub):
        pc = (pts - v.pos_enu) @ v.rotation_cam_from_world().T
        front = pc[:, 2] > 0.1
        uv = pc @ k.T
        uv = uv[:, :2] / np.where(front, uv[:, 2], 1.0)[:, None]
        ins = (front & (uv[:, 0] >= 0) & (uv[:, 0] < intr.width_px) & (uv[:, 1] >= 0)
               & (uv[:, 1] < intr.height_px))
        idx = np.flatnonzero(ins)
        if idx.size == 0:
            continue
        vec = pts[idx] - v.pos_enu
        d = np.linalg.norm(vec, axis=1)
        _, t = ren.first_hits(np.broadcast_to(v.pos_enu, (idx.size, 3)).copy(), vec / d[:, None])
        ok = np.isfinite(t) & (t >= d - OCCLUSION_TOL_M)
        cos_inc = -np.einsum("ij,ij->i", vec[ok] / d[ok, None], nrm[idx[ok]])
        out[i, idx[ok]] = np.degrees(np.arccos(np.clip(cos_inc, -1.0, 1.0)))
    return np.sort(out, axis=0), pts


def table(inc: np.ndarray, covered: np.ndarray) -> dict[str, Any]:
    """Completeness by the k-th smallest incidence and by the photos within each limit."""
    res: dict[str, Any] = {"kth": {}, "within": {}}
    for kth in (1, 2, 3):
        a = inc[kth - 1] if len(inc) >= kth else np.full(inc.shape[1], NO_VIEW_DEG)
        rows = []
        for lo in range(0, 90, BIN_DEG):
            sel = (a >= lo) & (a < lo + BIN_DEG)
            if sel.any():
                rows.append([lo, int(sel.sum()), float(covered[sel].mean())])
        res["kth"][kth] = rows
    for lim in LIMITS_DEG:
        n_in = (inc < lim).sum(axis=0)
        rows = []
        for lo, hi in COUNT_BINS:
            sel = (n_in >= lo) & (n_in < hi)
            if sel.any():
                rows.append([lo, int(sel.sum()), float(covered[sel].mean())])
        res["within"][lim] = rows
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plan", type=Path, required=True)
    ap.add_argument("--cloud", type=Path, required=True)
    ap.add_argument("--buildings", required=True, help="comma-separated building ids")
    ap.add_argument("--scale", type=float, default=0.08)
    ap.add_argument("--min-share", type=float, default=0.05)
    ap.add_argument("--threshold", type=float, default=0.30, help="metres")
    ap.add_argument("--json-out", type=Path, default=None)
    a = ap.parse_args(argv)
    inc, pts = incidences(a.plan, {int(b) for b in a.buildings.split(",")}, a.scale,
                          a.min_share)
    cloud = np.asarray(trimesh.load(str(a.cloud)).vertices, dtype=np.float64)
    dist, _ = cKDTree(cloud).query(pts, distance_upper_bound=4 * a.threshold)
    res = table(inc, dist <= a.threshold)
    print(f"{a.plan.name}: {len(pts)} wall samples, {len(inc)} photos; C @ "
          f"{100 * a.threshold:.0f} cm (samples)")
    for kth, rows in res["kth"].items():
        print(f"  by the photo with the {kth}-th smallest incidence: "
              + "  ".join(f"{lo}-{lo + BIN_DEG}: {100 * c:.0f}% ({n})" for lo, n, c in rows))
    for lim, rows in res["within"].items():
        print(f"  by photos within {lim} deg: "
              + "  ".join(f"{lo}+: {100 * c:.0f}% ({n})" for lo, n, c in rows))
    if a.json_out is not None:
        a.json_out.write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
