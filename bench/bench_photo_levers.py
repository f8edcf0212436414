"""Where the photos could come from (issue 13, part 2: "no more photos than TSP"): a probe.

Plans ``ours`` with the pruning pass off (the trajectories and photos as flown), then selects
photos greedily, forward, from two candidate sets, each scored by the planner's marginal gain
(the rise of sum min(h', cap) over the planner's own samples, planner.recon.capture_gain), lazy
(a candidate is re-scored when it reaches the top of the queue), until the planner's samples
reach each share of ``--stops``:

- ``photos``: the planner's own photos only (a forward selection instead of the pruning pass);
- ``along``: the planner's photos plus a photo every ``--dt`` seconds along each trajectory, at
  the trajectory's heading (a photo must be on the trajectory and at its yaw, the plan check)
  and at each gimbal pitch of ``CameraParams.pitch_set_deg``: fewer, better-placed in-flight
  photos, with the trajectories unchanged.

For each stop: photos, the share of the planner's samples at h' >= 12, and the held-out figure
(planner.yardstick.holdout; reported, never used to select). CPU times are process times.

    .venv/bin/python bench/bench_photo_levers.py --scene castle --dt 2 --stops 0.91 0.92 0.925
    .venv/bin/python bench/bench_photo_levers.py --scene castle --plan FILE  # a plan file of
                                                             #   that scene planned with
                                                             #   search.prune_captures false
"""

from __future__ import annotations

import argparse
import heapq
import sys
import time
from typing import Any

import numpy as np


def _along(plan: Any, dt_s: float, pitches_rad: list[float]) -> list[Any]:
    from planner.io import Capture

    out: list[Any] = []
    for v in plan.vehicles:
        tr = v.trajectory
        out += list(v.captures)
        for t in np.arange(tr.start_s + dt_s, tr.duration_s - dt_s, dt_s):
            pos = np.asarray(tr.position(float(t)), dtype=np.float64)
            yaw = float(tr.yaw(float(t)))
            out += [Capture(float(t), pos, yaw, p) for p in pitches_rad]
    return out


def forward(cands: list[Any], scene: Any, params: Any, cap_h: float,
            stops: list[float]) -> list[dict[str, Any]]:
    """Lazy greedy forward selection from ``cands`` (see the module docstring)."""
    from planner.mission import build_recon
    from planner.yardstick import holdout_coverage

    _, _, vis, recon = build_recon(scene, params)
    vis.cache_size = max(vis.cache_size, len(cands) + 1)
    c0 = time.process_time()
    vis.prefetch(np.unique(np.array([c.pos_enu for c in cands]), axis=0))

    def gain(k: int) -> float:
        c = cands[k]
        return float(recon.marginal_gain(np.asarray(c.pos_enu), c.yaw_rad, c.gimbal_pitch_rad,
                                         cap_h))

    heap = [(-gain(k), k) for k in range(len(cands))]
    heapq.heapify(heap)
    chosen: list[int] = []
    rows: list[dict[str, Any]] = []
    todo = sorted(stops)
    while heap and todo:
        _, k = heapq.heappop(heap)
        g = gain(k)
        if heap and g < -heap[0][0] - 1e-9:
            heapq.heappush(heap, (-g, k))
            continue
        if g <= 0.0:
            break
        c = cands[k]
        recon.commit(np.asarray(c.pos_enu), c.yaw_rad, c.gimbal_pitch_rad)
        chosen.append(k)
        while todo and recon.coverage_fraction() >= todo[0]:
            sel = [cands[j] for j in chosen]
            held = holdout_coverage(scene, params.camera, sel)
            rows.append({"stop": todo.pop(0), "photos": len(sel),
                         "own": recon.coverage_fraction(), "held_h12": held["coverage_h12"],
                         "cpu_s": time.process_time() - c0})
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scene", default="castle")
    ap.add_argument("--uavs", type=int, default=3)
    ap.add_argument("--dt", type=float, default=2.0, help="seconds between along candidates")
    ap.add_argument("--cap-h", type=float, default=14.0, help="h' cap of the gain")
    ap.add_argument("--stops", type=float, nargs="+", default=[0.91, 0.92, 0.925])
    ap.add_argument("--plan", default=None, help="use this plan file instead of planning")
    a = ap.parse_args(argv)
    from planner.mission import plan_mission
    from planner.params import PlannerParams
    from planner.scene import build_scene

    p = PlannerParams()
    p = p.model_copy(update={"search": p.search.model_copy(update={"prune_captures": False})})
    scene = build_scene(a.scene)
    if a.plan:
        from planner.io import read_plan

        plan = read_plan(a.plan)
    else:
        plan = plan_mission(scene, p, a.uavs, None, p.seed, None)
    flat = [c for v in plan.vehicles for c in v.captures]
    pitches = [float(np.radians(d)) for d in p.camera.pitch_set_deg]
    print(f"### {a.scene}: {len(flat)} photos as planned (no pruning)\n")
    print("| candidates | n candidates | stop (own share) | photos | own h'>=12 | held-out "
          "h'>=12 | CPU (s) |\n|---|---|---|---|---|---|---|")
    for name, cands in (("photos", flat), (f"along (every {a.dt:g} s, 4 pitches)",
                                           _along(plan, a.dt, pitches))):
        for r in forward(cands, scene, p, a.cap_h, a.stops):
            print(f"| {name} | {len(cands)} | {r['stop']:.3f} | {r['photos']} | "
                  f"{r['own']:.1%} | {r['held_h12']:.1%} | {r['cpu_s']:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
