"""Benchmark of scene preparation and reconstructability estimation on ``school`` (issue 2).

Run: ``.venv/bin/python bench/bench_estimation.py [--scene school] [--views 500]``

Prints, against the issue's targets (2-core machine):
- scene preparation: build/load, >= 20,000 surface samples, candidates, clearance field (<= 15 s);
- direction-independent visibility of 10,000 candidates (<= 30 s);
- a contribution query for one candidate over all directions against a state with 500 committed
  views (<= 2 ms median);
- a commit (<= 5 ms median);
- peak memory (< 2 GB, ``resource.getrusage`` max RSS).
Also the loss map and task selection time. Exit status 1 when a target is missed.
"""

from __future__ import annotations

import argparse
import resource
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from planner.params import PlannerParams
from planner.recon import (
    Camera,
    ReconState,
    Visibility,
    candidate_viewpoints,
    loss_map,
    n_tasks_for,
    select_tasks,
)
from planner.scene import SafeSpace, build_scene, sample_surface


def _line(name: str, value: float, unit: str, target: float | None, ok: bool | None,
          op: str) -> str:
    tgt = "" if target is None else f"  (target {op} {target:g} {unit})".replace(" )", ")")
    verdict = "" if ok is None else ("  OK" if ok else "  MISSED")
    return f"{name:<52} {value:10.3f} {unit}{tgt}{verdict}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    ap.add_argument("--scene", default="school")
    ap.add_argument("--views", type=int, default=500, help="committed views in the state")
    ap.add_argument("--n-vis", type=int, default=10_000, help="candidates for visibility")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    params = PlannerParams()
    rng = np.random.default_rng(args.seed)
    ok_all = True
    out: list[str] = []

    def report(name: str, value: float, unit: str, target: float | None = None,
               lower_better: bool = True) -> None:
        nonlocal ok_all
        ok = None if target is None else (value <= target if lower_better else value >= target)
        if ok is False:
            ok_all = False
        op = ("<" if unit == "MB" else "<=") if lower_better else ">="
        line = _line(name, value, unit, target, ok, op)
        out.append(line)
        print(line, flush=True)

    # ---------------------------------------------------------------- preparation
    t0 = time.perf_counter()
    scene = build_scene(args.scene)
    t_load = time.perf_counter() - t0
    t1 = time.perf_counter()
    samples = sample_surface(scene, params.sampling)
    t_samp = time.perf_counter() - t1
    t1 = time.perf_counter()
    space = SafeSpace(scene, params)
    t_space = time.perf_counter() - t1
    t1 = time.perf_counter()
    cands = np.asarray(candidate_viewpoints(scene, space, params), dtype=np.float64)
    t_cand = time.perf_counter() - t1
    t_prep = time.perf_counter() - t0
    n_s = len(samples.points)
    print(f"scene {args.scene}: {len(scene.mesh.faces)} faces, {n_s} samples, "
          f"{len(cands)} candidates")
    report("  build/load scene", t_load, "s")
    report("  surface samples", t_samp, "s")
    report("  safe space (clearance field)", t_space, "s")
    report("  candidate viewpoints", t_cand, "s")
    report("scene preparation total", t_prep, "s", 15.0)
    report("surface samples (count)", float(n_s), "", 20_000, lower_better=False)

    # ---------------------------------------------------------------- visibility
    camera = Camera(params.camera)
    vis = Visibility(scene.mesh, samples, camera)
    if len(cands) >= args.n_vis:
        pick = rng.choice(len(cands), size=args.n_vis, replace=False)
        probe = cands[pick]
    else:  # fewer candidates than asked: jittered copies make up the count (same workload)
        extra = cands[rng.integers(len(cands), size=args.n_vis - len(cands))]
        extra = extra + rng.uniform(-0.5, 0.5, extra.shape)
        probe = np.vstack([cands, extra])
    t1 = time.perf_counter()
    vis.precompute(probe)
    t_vis = time.perf_counter() - t1
    counts = vis.precomputed_counts()
    report(f"visibility of {len(probe)} candidates (dir.-independent)", t_vis, "s", 30.0)
    print(f"  visible samples per candidate: median {np.median(counts):.0f}, "
          f"max {counts.max()}, {counts.sum():.3g} visible pairs")

    # ---------------------------------------------------------------- state with N views
    # Built as a greedy search would: each step queries 16 random candidates and commits the
    # best direction of the best one, so views cluster where there is most to gain and points
    # collect many observations (the hard case for the padded observation arrays). Candidates
    # are those of the visibility run (their direction-independent visibility is cached).
    state = ReconState(samples, camera, vis, params.recon)
    pool = np.arange(len(probe))
    t1 = time.perf_counter()
    for _ in range(args.views):
        trial = rng.choice(pool, size=16, replace=False)
        best_c, best_i, best_k = -1.0, 0, 0
        for i in trial:
            c, k = state.query(probe[i])
            if c[k] > best_c:
                best_c, best_i, best_k = float(c[k]), int(i), int(k)
        state.commit_direction(probe[best_i], best_k)
    t_fill = time.perf_counter() - t1
    n_commit = state.n_views
    st = state.stats()
    print(f"state: {state.n_views} views committed in {t_fill:.2f} s (16 queries + 1 commit "
          f"each); coverage {st['coverage_fraction']:.3f}, mean h' {st['mean_h_prime']:.2f}, "
          f"seen {st['seen_fraction']:.3f}, observations per point: max "
          f"{int(state.n_observations.max())}, mean over seen points "
          f"{state.n_observations[state.n_observations > 0].mean():.1f}")
    q_ids = rng.choice(pool, size=min(400, len(pool)), replace=False)
    qt = []
    for i in q_ids:
        t1 = time.perf_counter()
        state.query(probe[i])
        qt.append(time.perf_counter() - t1)
    report(f"query over {camera.n_directions} directions, median", 1e3 * float(np.median(qt)),
           "ms", 2.0)
    report("query, 90th percentile", 1e3 * float(np.percentile(qt, 90)), "ms")
    heavy = np.argsort(-vis.precomputed_counts()[: len(probe)])[:100]
    ht = []
    for i in heavy:
        t1 = time.perf_counter()
        state.query(probe[i])
        ht.append(time.perf_counter() - t1)
    report("query, the 100 candidates seeing most samples, median", 1e3 * float(np.median(ht)),
           "ms")
    fresh = rng.uniform(-0.5, 0.5, (100, 3)) + cands[rng.integers(len(cands), size=100)]
    ut = []
    for p in fresh:
        t1 = time.perf_counter()
        state.query(p)
        ut.append(time.perf_counter() - t1)
    report("query at an uncached position (+ its visibility), median",
           1e3 * float(np.median(ut)), "ms")
    ct = []
    for i in q_ids[:200]:
        _, best = state.query(probe[i])
        t1 = time.perf_counter()
        state.commit_direction(probe[i], best)
        ct.append(time.perf_counter() - t1)
    report("commit, median", 1e3 * float(np.median(ct)), "ms", 5.0)
    t1 = time.perf_counter()
    state.rollback(n_commit)
    report("rollback of 200 commits", time.perf_counter() - t1, "s")
    t1 = time.perf_counter()
    state.copy()
    report("state copy", 1e3 * (time.perf_counter() - t1), "ms")

    # ---------------------------------------------------------------- loss map
    t1 = time.perf_counter()
    lmap = loss_map(samples, state.h_prime, params.rlm, params.recon, camera.d_max_m,
                    extent_xy=scene.bounds_m[:, :2])
    tasks, _ = select_tasks(lmap, n_tasks_for(scene, params.rlm), camera.d_max_m)
    report(f"loss map {lmap.shape[0]}x{lmap.shape[1]} + {len(tasks)} tasks",
           1e3 * (time.perf_counter() - t1), "ms")

    rss_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    report("peak memory (max RSS)", rss_mb, "MB", 2048.0)
    print("all targets met" if ok_all else "some targets MISSED")
    return 0 if ok_all else 1


if __name__ == "__main__":
    sys.exit(main())
