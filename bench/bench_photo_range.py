"""Where a plan's photos are taken and how far they see (issues 13 and 15): a probe.

For each plan file (any method: ours, a baseline), every photo is classified and measured:

- **kind**: at a trajectory knot (a viewpoint of the search, a TSP view, a line end) or inside a
  segment (a mid-segment photo), and whether the vehicle is at rest (speed < 0.2 m/s) there;
- **gimbal pitch** (counts per pitch);
- **image range** (planner.recon.image_range): the share of a 12 x 8 grid of image rays whose
  first hit on the mesh is beyond d_max (the GSD limit) and beyond 1.5 d_max, and the median
  hit distance over d_max;
- **what the heuristic sees** (the planner's own samples, planner.recon.visibility: within
  d_max, incidence < 85 deg, unoccluded, in the image): the distance of each seen sample over
  d_max and its incidence angle, pooled over all photos, as histograms;
- **gain per photo**: the photos committed in mission-time order (all vehicles merged), each
  photo's marginal gain (planner.recon.capture_gain's rise of sum min(h', cap), plus k7 per new
  point) just before it, in units of k7 (one new point's worth), by kind.

- with ``--building ID`` (issue 15's measure): of the photos that see at least 5 % of that
  building's truth samples (daemon.reconstruct.views_seeing at ``--scale``, the rule of
  bench_reconstruct), the share whose median distance to the part of the building they see
  (unoccluded, any range) is beyond d_max and beyond 60 m.

    .venv/bin/python bench/bench_photo_range.py --scene demo PLAN.json [PLAN2.json ...]
    .venv/bin/python bench/bench_photo_range.py --scene demo --building 1 PLAN.json
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

DIST_BINS = (0.0, 0.25, 0.5, 0.75, 1.0)  # over d_max
ANGLE_BINS_DEG = (0.0, 30.0, 60.0, 85.0)
REST_SPEED_MPS = 0.2
KNOT_TOL_S = 1e-3


def photo_rows(plan: Any, scene: Any, params: Any) -> tuple[list[dict[str, Any]], Any]:
    """Per photo: kind, pitch, far shares, seen-sample distances and angles, gain."""
    from planner.mission import build_recon
    from planner.recon import ImageRange

    _, camera, vis, recon = build_recon(scene, params)
    rng_far = ImageRange(vis._occ, camera, far_factor=1.0)
    d_max = camera.d_max_m
    cap = params.search.capture_gain_cap_h or 14.0
    caps: list[tuple[float, Any, Any]] = []
    for v in plan.vehicles:
        knots = np.asarray(v.trajectory.knot_times_s(), dtype=np.float64)
        for c in v.captures:
            caps.append((float(c.t_s), c, (v.trajectory, knots)))
    caps.sort(key=lambda x: x[0])
    rows: list[dict[str, Any]] = []
    for t, c, (tr, knots) in caps:
        pos = np.asarray(c.pos_enu, dtype=np.float64)
        speed = float(np.linalg.norm(np.asarray(tr.derivative(t, 1))[:3]))
        at_knot = bool(np.min(np.abs(knots - t)) < KNOT_TOL_S)
        hits = rng_far.hit_distances_m(pos, c.yaw_rad, c.gimbal_pitch_rad) / d_max
        fin = hits[np.isfinite(hits)]
        vs = vis.view_set(pos)
        sel = np.flatnonzero(camera.in_fov(pos, c.yaw_rad, c.gimbal_pitch_rad,
                                           vs.offsets.astype(np.float64) + pos)) if vs.size \
            else np.zeros(0, dtype=np.int64)
        gain = recon.marginal_gain(pos, c.yaw_rad, c.gimbal_pitch_rad, cap) / params.recon.k7
        recon.commit(pos, c.yaw_rad, c.gimbal_pitch_rad)
        rows.append({
            "kind": "knot" if at_knot else "mid", "rest": speed < REST_SPEED_MPS,
            "pitch_deg": round(float(np.degrees(c.gimbal_pitch_rad))),
            "far1": float(np.count_nonzero(fin > 1.0) / hits.size),
            "far15": float(np.count_nonzero(fin > 1.5) / hits.size),
            "median_hit": float(np.median(fin)) if fin.size else float("inf"),
            "dist": np.asarray(vs.dist_m[sel], dtype=np.float64) / d_max,
            "angle": np.degrees(np.arccos(np.clip(vs.cos_incidence[sel], -1.0, 1.0))),
            "gain_k7": float(gain),
        })
    return rows, recon


def _hist(x: Any, bins: tuple[float, ...]) -> str:
    h, _ = np.histogram(x, bins=np.asarray(bins))
    tot = max(int(h.sum()), 1)
    return " / ".join(f"{100.0 * k / tot:.0f}" for k in h)


def report(name: str, rows: list[dict[str, Any]], recon: Any) -> str:
    n = len(rows)
    kinds = {k: [r for r in rows if r["kind"] == k] for k in ("knot", "mid")}
    rest = sum(r["rest"] for r in rows)
    pitches: dict[int, int] = {}
    for r in rows:
        pitches[r["pitch_deg"]] = pitches.get(r["pitch_deg"], 0) + 1
    dist = np.concatenate([r["dist"] for r in rows]) if rows else np.zeros(0)
    ang = np.concatenate([r["angle"] for r in rows]) if rows else np.zeros(0)
    far1 = np.array([r["far1"] for r in rows])
    far15 = np.array([r["far15"] for r in rows])
    med = np.array([r["median_hit"] for r in rows])
    lines = [f"| {name} | {n} | {len(kinds['knot'])} / {len(kinds['mid'])} | {rest} | "
             + ", ".join(f"{p}: {k}" for p, k in sorted(pitches.items())) + " | "
             f"{far1.mean():.1%} / {far15.mean():.1%} | "
             f"{np.mean(med > 1.0):.0%} / {np.mean(med > 1.5):.0%} | "
             f"{np.mean(far1 > 0.5):.0%} | "
             f"{_hist(dist, DIST_BINS)} | {_hist(ang, ANGLE_BINS_DEG)} | "
             + " / ".join(f"{np.median([r['gain_k7'] for r in kinds[k]]):.0f}" if kinds[k]
                          else "-" for k in ("knot", "mid"))
             + f" | {recon.coverage_fraction():.1%} |"]
    return "\n".join(lines)


HEADER = ("| plan | photos | at knot / mid-segment | at rest | pitch (deg: photos) | "
          "image beyond d_max / 1.5 d_max (mean share) | photos whose median hit is beyond "
          "d_max / 1.5 d_max | photos with > 50 % of the image beyond d_max | seen samples' "
          "distance / d_max 0-.25/.25-.5/.5-.75/.75-1 (%) | incidence 0-30/30-60/60-85 deg (%) | "
          "median gain knot / mid (k7) | own h'>=12 |\n|---|---|---|---|---|---|---|---|---|---|"
          "---|---|")


FAR_M = 60.0  # issue 15's second distance (docs/benchmarks.md, "Reconstruction quality")
MIN_SHARE = 0.05  # bench_reconstruct's --min-share
OCCLUSION_SLACK_M = 0.05  # daemon.reconstruct.subset: a hit this short of the point still sees it


def building_range(plan_path: Path, building: int, scale: float) -> str:
    """Issue 15's measure of one plan on one building (see the module docstring)."""
    from daemon.reconstruct import (
        Renderer,
        ScoreParams,
        building_ids,
        intrinsics_for,
        load_source,
        truth_samples,
        views_seeing,
    )

    scene, views, camera, _ = load_source(plan_path)
    intr = intrinsics_for(camera, scale)
    used = views_seeing(scene, views, {building}, intr, MIN_SHARE, ScoreParams())
    fb = building_ids(scene)
    truth = truth_samples(scene, ScoreParams(), fb)
    pts = truth.points[(truth.building == building) & (truth.points[:, 2] > 0.0)]
    renderer = Renderer(scene.mesh)
    k = intr.matrix()
    d_max = float(camera.d_max_m)
    med = []
    for v in used:
        pc = (pts - v.pos_enu) @ v.rotation_cam_from_world().T
        front = pc[:, 2] > 0.1
        uv = pc[front] @ k.T
        uv = uv[:, :2] / uv[:, 2:]
        inside = ((uv[:, 0] >= 0) & (uv[:, 0] < intr.width_px) & (uv[:, 1] >= 0)
                  & (uv[:, 1] < intr.height_px))
        cand = pts[front][inside]
        vec = cand - v.pos_enu
        dist = np.linalg.norm(vec, axis=1)
        _, t = renderer.first_hits(np.broadcast_to(v.pos_enu, vec.shape).copy(),
                                   vec / dist[:, None])
        seen = np.isfinite(t) & (t >= dist - OCCLUSION_SLACK_M)
        if seen.any():
            med.append(float(np.median(dist[seen])))
    m = np.asarray(med)
    return (f"| {plan_path.stem} | {len(used)} / {len(views)} | {np.mean(m > d_max):.0%} | "
            f"{np.mean(m > FAR_M):.0%} | {np.median(m):.1f} |")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="demo")
    ap.add_argument("plans", nargs="+", type=Path)
    ap.add_argument("--building", type=int, default=None, help="issue 15's measure on it")
    ap.add_argument("--scale", type=float, default=0.08, help="image scale (bench_reconstruct)")
    a = ap.parse_args(argv)
    if a.building is not None:
        print(f"| plan | photos seeing building {a.building} (used / plan) | median distance "
              f"beyond d_max | beyond {FAR_M:g} m | median of the medians (m) |\n"
              "|---|---|---|---|---|")
        for path in a.plans:
            print(building_range(path, a.building, a.scale), flush=True)
        return 0
    from planner.io import read_plan
    from planner.params import PlannerParams
    from planner.scene import build_scene

    scene = build_scene(a.scene)
    params = PlannerParams()
    print(HEADER)
    for path in a.plans:
        rows, recon = photo_rows(read_plan(path), scene, params)
        print(report(path.stem, rows, recon), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
