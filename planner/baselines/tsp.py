"""The TSP baseline (``reconfleet baseline tsp``): a Smith-style plan (Smith et al. 2018).

Greedy view selection over the candidate viewpoints and the camera's direction set on the
ADDITIVE heuristic h (eq. 5): a view's gain is the sum over the points it sees of
min(dh, h_goal - h)+ (h_goal: the h at which h' reaches good_h) plus k7 per newly seen point
(without it the first view has no pair and no gain); stochastic greedy (each step evaluates
``TSP_SAMPLE`` random candidates), until the coverage target, ``TSP_MAX_VIEWS`` or no gain
(``tsp_select``; the loop is planner.recon.greedy_views, shared with the search's view
attractors); then a nearest-neighbour tour improved by 2-opt (``tour.open_tour``), cut into
one piece per vehicle (``_split_views``; a view within the baselines' separation of another
vehicle's launch column is flown by the vehicle of the nearest column, ``_to_column_owner``)
and flown stopping at each view (the legs: planner.baselines.tsp_route, out of the other
vehicles' launch columns). A view reached sooner than the camera's ``min_capture_interval_s``
after the previous photo is waited for (a hover at the leg's start). TSP's views and roadmap
nodes keep d_clear with the search's margin for its targets (``TARGET_CLEARANCE_MARGIN_M``: a
view just at d_clear failed the validity check at 2.93 m from the mesh on demo).

``tsp_plans_at``: ``tsp_plan``'s plans at several coverage targets from one greedy selection
(TSP's photo-coverage curve, bench/bench_photo_coverage.py).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np

from planner.arrays import FloatArray
from planner.baselines.paper import (
    Leg,
    baseline_separation_m,
    finish_plan,
    launch_columns,
    start_points,
)
from planner.baselines.tour import open_tour
from planner.baselines.tsp_route import EDGE_PROBE_SPACING_M, Roadmap
from planner.errors import PlanningError
from planner.io.planfile import Plan
from planner.params import PlannerParams
from planner.recon.greedy_views import GREEDY_MAX_VIEWS, GREEDY_SAMPLE, greedy_views
from planner.scene.scene import Scene
from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M
from planner.search.kernels import Keepout

log = logging.getLogger(__name__)

# the greedy selection's sample per step and its cap on views (planner.recon.greedy_views, where
# the cap's reason is written)
TSP_SAMPLE = GREEDY_SAMPLE
TSP_MAX_VIEWS = GREEDY_MAX_VIEWS


@dataclass
class TspSelection:
    """The greedy selection: candidates (m, 3), the views in order ((candidate, direction)) and
    the planner's coverage after each."""

    cands: FloatArray
    views: list[tuple[int, int]]
    cov_after: list[float]


def tsp_select(scene: Scene, params: PlannerParams, target: float) -> TspSelection:
    """The greedy selection run to ``target`` (see the module docstring)."""
    from planner.mission.prep import build_recon, safe_space
    from planner.recon.candidates import candidate_viewpoints

    _, _, _, recon = build_recon(scene, params)
    space = safe_space(scene, params)
    cands = np.asarray(candidate_viewpoints(scene, space, params), dtype=np.float64)
    if len(cands):
        clr = np.asarray(space.clearance_m(cands)) - float(space.error_bound_m)
        cands = cands[clr >= params.safety.d_clear_m + TARGET_CLEARANCE_MARGIN_M]
    if len(cands) == 0:
        raise PlanningError("no safe candidate viewpoint for the baseline")
    views, cov_after = greedy_views(recon, cands, target, params.seed, TSP_SAMPLE,
                                    TSP_MAX_VIEWS)
    return TspSelection(cands, views, cov_after)


def tsp_plan(scene: Scene, params: PlannerParams, n_uavs: int = 3,
             launch_enu: FloatArray | None = None) -> Plan:
    """Smith-style greedy views + 2-opt tour, stop at each view, split into n_uavs pieces."""
    return tsp_plans_at(scene, params, [params.recon.target_fraction], n_uavs, launch_enu)[0]


def tsp_plans_at(scene: Scene, params: PlannerParams, targets: list[float], n_uavs: int = 3,
                 launch_enu: FloatArray | None = None,
                 selection: TspSelection | None = None) -> list[Plan]:
    """One TSP plan per coverage target (``recon.target_fraction`` in (0, 1]), from ONE greedy
    selection run to the highest: the selection is sequential and seeded, so the plan at a
    target is exactly the one ``tsp_plan`` makes with that ``target_fraction`` (its views are
    the prefix up to the first view that reaches it; the test checks it). Each plan's
    ``metrics["tsp_stop"]`` says why its selection ended: "coverage target", "view cap"
    (``TSP_MAX_VIEWS``) or "no gain"; its ``planning_time_s`` counts from the start of the
    shared selection. ``selection``: ``tsp_select``'s to at least max(targets), reused (the
    selection depends on neither the fleet nor the launch points)."""
    from planner.mission.prep import safe_space
    from planner.recon.camera import Camera
    from planner.recon.candidates import lattice_spacing_m
    from planner.scene import launch_points

    if not targets or not all(0.0 < t <= 1.0 for t in targets):
        raise ValueError(f"coverage targets must be shares in (0, 1], got {targets!r}")
    t0 = time.monotonic()
    launch = launch_points(scene, n_uavs, launch_enu)
    sel = selection if selection is not None else tsp_select(scene, params, max(targets))
    cands, views, cov_after = sel.cands, sel.views, sel.cov_after
    yaw, pitch = Camera(params.camera).directions()
    space = safe_space(scene, params)
    sep_m = baseline_separation_m(params)
    roadmap = Roadmap(cands, space, params, float(lattice_spacing_m(scene, params)), sep_m)
    columns = launch_columns(launch, start_points(scene, params, n_uavs, launch))
    rp = params.recon
    plans = []
    for target in targets:
        n_t = next((j + 1 for j, c in enumerate(cov_after) if c >= target), len(views))
        stop = ("coverage target" if n_t and cov_after[n_t - 1] >= target
                else "view cap" if n_t >= TSP_MAX_VIEWS else "no gain")
        chosen = views[:n_t]
        order = open_tour(cands[[v[0] for v in chosen]], launch[0])
        chosen = [chosen[i] for i in order]
        legs = [Leg(np.array([cands[i], cands[i]]), float(yaw[k]), float(pitch[k]), [1.0])
                for i, k in chosen]
        log.info("tsp baseline: %d views, coverage %.3f (%s)", n_t,
                 cov_after[n_t - 1] if n_t else 0.0, stop)
        p_t = params.model_copy(update={"recon": rp.model_copy(
            update={"target_fraction": target})})
        pieces = _to_column_owner(_split_views(legs, n_uavs), columns, sep_m)
        plan = finish_plan(scene, p_t, launch, pieces, "tsp", t0, roadmap.connect)
        plan.metrics["tsp_stop"] = stop
        plans.append(plan)
    return plans


def _split_views(legs: list[Leg], n: int) -> list[list[Leg]]:
    """n consecutive pieces of the tour of about equal length (tour length between views)."""
    if not legs:
        return [[] for _ in range(n)]
    p = np.array([lg.pts[-1] for lg in legs])
    step = np.concatenate([[0.0], np.linalg.norm(np.diff(p, axis=0), axis=1)])
    cum = np.cumsum(step)
    total = max(float(cum[-1]), 1e-9)
    k = np.minimum((cum / total * n).astype(int), n - 1)
    return [[lg for lg, kk in zip(legs, k, strict=True) if kk == i] for i in range(n)]


def _to_column_owner(pieces: list[list[Leg]], columns: list[Keepout], sep_m: float
                     ) -> list[list[Leg]]:
    """The pieces with each view that lies within ``sep_m`` (+ half the probe spacing) of
    another vehicle's launch column moved to the vehicle of the nearest such column (its own
    counts when the view is within that of it too; a tie keeps the view), into its piece where
    it lengthens the tour least (a crew gives the photos above a launch point to the vehicle
    launched there; no other may fly there). So a view is never flown nearer to another
    vehicle's column than to the flying vehicle's own (at least half the launch spacing away
    when both are that close). Unchanged when no view is that close. Before (to 2026-12-25) a
    view within reach of its own column stayed even when another's was nearer: with launch
    points closer than 2 x (sep_m + 0.25 m) it could be flown within d_safe of that column (no
    plan of the benches had such a view; statue's views near two columns are ties)."""
    need = sep_m + EDGE_PROBE_SPACING_M / 2
    out = [list(p) for p in pieces]
    moves: list[tuple[Leg, int]] = []
    for i in range(len(out)):
        stay = []
        for lg in out[i]:
            d = [float(c.distance(lg.pts[-1:])[0]) for c in columns]
            near = [j for j, dj in enumerate(d) if j != i and dj < need]
            # min keeps the first of equals: its own column first, so a tie stays
            owner = min(([i] if d[i] < need else []) + near, key=lambda jj: d[jj], default=i)
            if owner == i:  # clear of the others, or nearest its own column
                stay.append(lg)
            else:
                moves.append((lg, owner))
        out[i] = stay
    for lg, j in moves:
        out[j].insert(_cheapest_slot(out[j], lg.pts[-1]), lg)
    if moves:
        log.info("tsp baseline: %d views within a launch column's separation flown by its "
                 "vehicle", len(moves))
    return out


def _cheapest_slot(piece: list[Leg], p: FloatArray) -> int:
    """Where in piece (a list of views) inserting a view at p (3,) adds the least tour length."""
    if not piece:
        return 0
    q = np.array([lg.pts[-1] for lg in piece])
    d = np.linalg.norm(q - p, axis=1)
    add = np.concatenate([[d[0]], d[:-1] + d[1:] - np.linalg.norm(np.diff(q, axis=0), axis=1),
                          [d[-1]]])
    return int(np.argmin(add))


__all__ = ["TSP_MAX_VIEWS", "TSP_SAMPLE", "TspSelection", "tsp_plan", "tsp_plans_at",
           "tsp_select"]
