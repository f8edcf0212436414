"""Held-out coverage per surface group of plan files (planner.recon.surface_groups).

    .venv/bin/python bench/bench_surface_groups.py PLAN.json [PLAN.json ...] [--building 1] \
        [--count-max-incidence-deg 60] [--count-max-distance-m 27]

The yardstick's held-out samples (planner.yardstick.holdout: another seed, 1 per m^2) split by
the planner's groups (building x orientation), each plan's captures committed to a fresh
ReconState over them; prints h' >= 8 / 12 / 16 per group of the chosen building (all with
``--building -1``) and the worst group at h' >= 12. Any method's plan file works (baselines
too): the figures depend on the plan's captures and its scene only. ``--count-max-incidence-deg``
counts a photo towards a sample only within that incidence (the planner's
``recon.count_max_incidence_deg``, planner.recon.visibility.counted_cos_min): the share of each
group covered by the views the dense stage measures well (docs/benchmarks.md h-angle15).
``--count-max-distance-m`` likewise counts a photo only within that distance of the sample
(the planner's ``recon.count_max_distance_m``, counted_range_m; h's w3 keeps the camera's
d_max; h-near15). Also prints the share of all held-out samples at h' >= 12.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("plans", nargs="+")
    ap.add_argument("--building", type=int, nargs="+", default=[1], help="-1: every building")
    ap.add_argument("--count-max-incidence-deg", type=float, default=None,
                    help="count a view only within this incidence (default: the camera's)")
    ap.add_argument("--count-max-distance-m", type=float, default=None,
                    help="count a view only within this distance (default: the camera's d_max)")
    args = ap.parse_args(argv)
    from planner.io import read_plan
    from planner.params import ReconParams
    from planner.recon import Camera, ReconState, Visibility
    from planner.recon.surface_groups import surface_groups
    from planner.yardstick import HoldoutParams, holdout_samples, plan_params, scene_of_plan

    hp = HoldoutParams()
    for path in args.plans:
        plan = read_plan(path)
        params = plan_params(plan)
        scene = scene_of_plan(plan, params)
        samples = holdout_samples(scene, hp)
        camera = Camera(params.camera)
        vis = Visibility(scene.mesh, samples, camera,
                         max_incidence_deg=args.count_max_incidence_deg,
                         max_distance_m=args.count_max_distance_m)
        recon = ReconState(samples, camera, vis, ReconParams())
        caps = [c for v in plan.vehicles for c in v.captures]
        for c in caps:
            recon.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
        groups = surface_groups(scene, samples, params.recon)
        cov = {t: groups.coverage(recon.h_prime, t) for t in hp.thresholds}
        lim = args.count_max_incidence_deg
        print(f"{path}: {len(caps)} photos, max mission time {plan.max_time_s:.0f} s, views "
              f"counted within {lim if lim is not None else params.camera.max_incidence_deg:g} "
              f"deg incidence and {vis.d_max_m:g} m; all samples at h' >= 12: "
              f"{100 * float(np.mean(recon.h_prime >= 12.0)):.1f} %")
        for g in range(groups.n_groups):
            if -1 in args.building or int(groups.building[g]) in args.building:
                figs = " / ".join(f"{100 * cov[t][g]:.1f}" for t in hp.thresholds)
                print(f"  {groups.name[g]:24s} {groups.size[g]:5d} held-out samples, "
                      f"h' >= {' / '.join(f'{t:g}' for t in hp.thresholds)}: {figs} %")
        c12 = groups.coverage(recon.h_prime, 12.0)
        worst = int(np.argmin(c12))
        print(f"  worst group at h' >= 12: {groups.name[worst]} {100 * c12[worst]:.1f} %")
    return 0


if __name__ == "__main__":
    sys.exit(main())
