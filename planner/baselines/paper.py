"""The paper's comparison plans (section 4.4), in the plan-file format: ``reconfleet baseline``.

- ``oblique_plan`` (in ``planner.baselines.oblique``, where the rules are written; it uses this
module's
  ``Leg``/``split_legs``/``finish_plan``): oblique photography as users fly it: a double grid at
  the altitude of the target GSD over the roofs, nadir plus a tilted camera in four directions,
  80/70 % overlap.
- ``tsp_plan``: a Smith-style plan (Smith et al. 2018): greedy view selection over the candidate
  viewpoints and the camera's direction set on the ADDITIVE heuristic h (eq. 5): a view's gain is
  the sum over the points it sees of min(dh, h_goal - h)+ (h_goal: the h at which h' reaches
  good_h) plus k7 per newly seen point (without it the first view has no pair and no gain);
  stochastic greedy (each step evaluates ``tsp_sample`` random candidates), until the coverage
  target, ``tsp_max_views`` or no gain; then a nearest-neighbour tour improved by 2-opt, flown
  stopping at each view; legs whose straight line is not clear of the mesh follow the shortest
  path on a roadmap of adjacent candidates. A view reached sooner than the camera's
  ``min_capture_interval_s`` after the previous photo is waited for (a hover at the leg's start).
- ``tsp_plans_at``: ``tsp_plan``'s plans at several coverage targets from one greedy selection
  (TSP's photo-coverage curve, bench/bench_photo_coverage.py); the tour is ``tour.open_tour``.

Both tours are cut into N consecutive pieces of about equal length (at leg boundaries), one per
vehicle, as the paper did for fairness; each vehicle climbs from its start point, flies its
piece, returns and descends to its start point. The pieces are not planned around each other;
what a crew flying them would do is done instead (``finish_plan``): a vehicle whose piece would
come closer than d_safe + ``separation_margin_m`` (where the monitor would pause it) to an
earlier vehicle's waits at its start point, in ``START_DELAY_STEP_S`` steps, until it does not
(at most until every earlier vehicle is back: then waiting cannot help). Measured on demo
(2026-12-24, 3 vehicles): the oblique survey's pieces 2 and 3 wait 65 s and 290 s (they came
0.66 m and 2.80 m apart; max mission time 1011 -> 1152 s), TSP's piece 2 10 s (2.35 m). TSP's
views and roadmap nodes keep d_clear with the search's margin for its targets
(``TARGET_CLEARANCE_MARGIN_M``: a view just at d_clear failed the validity check at 2.93 m from the
mesh on demo), the roadmap's edges are
checked along their whole length (``_roadmap``, ``EDGE_PROBES``; before, at their midpoint
only), and a roadmap leg is flown through its waypoints without stopping only where that smooth
curve keeps d_clear, else rest to rest along the checked edges. ``metrics.valid``/``reasons``
still say whether the result is valid; ``reconfleet baseline`` writes the plan either way and
prints the verdict.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from planner.arrays import FloatArray
from planner.baselines.tour import open_tour
from planner.errors import PlanningError
from planner.frames import wrap_angle_rad
from planner.io.planfile import Capture, Plan, VehiclePlan, plan_params_dict
from planner.params import PlannerParams
from planner.scene.scene import Scene
from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M
from planner.traj.trajectory import PiecewiseQuintic, concatenate, hold, min_jerk_through
from planner.yardstick.evaluate import scene_reload_args

log = logging.getLogger(__name__)

TSP_SAMPLE = 80
# a leg delayed for the camera starts this much after the interval (float round-off)
_INTERVAL_SLACK_S = 1e-4
# A bound on planning time only: the greedy selection stops at the coverage target first on every
# built-in scene (school needs about 1500 views for 92 %). At 900 it stopped school at 56 %, which
# made the baseline's mission time incomparable with a plan that reaches the target.
TSP_MAX_VIEWS = 3000
# a piece that would break the separation waits at its start point in steps of this (s)
START_DELAY_STEP_S = 5.0
# points checked along each roadmap edge (evenly spaced, ends included): at least this many, and
# at most EDGE_PROBE_SPACING_M apart
EDGE_PROBES = 5
# the roadmap's probes are at most this far apart and must clear d_clear by the search's target
# margin (TARGET_CLEARANCE_MARGIN_M): the clearance field is 1-Lipschitz, so the whole edge keeps
# d_clear + margin - spacing / 2 on the field, above what the validity check's bound along a
# trajectory needs. Before (5 probes at d_clear), a castle edge probed at 3.10 m had 3.08 m
# between its probes and the check's bound along it (2.98 m) failed the TSP plan, with the mesh
# 5.1 m away (2026-12-24; 51 of 204,582 castle edges dropped, the roadmap still connected).
EDGE_PROBE_SPACING_M = 0.5


@dataclass
class Leg:
    """Waypoints (k >= 2, 3) flown rest to rest; captures at fractions of the leg's arc length
    (``at``, 0..1) with one heading and pitch (``yaw`` is also the heading along the leg)."""

    pts: FloatArray
    yaw: float
    pitch: float
    at: list[float]
    v_cap_mps: float | None = None  # horizontal speed limit of this leg (None: the vehicle's)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.pts, axis=0), axis=1).sum())


def _fly(legs: list[Leg], limits: Any, interval_s: float = 0.0
         ) -> tuple[PiecewiseQuintic, list[Capture]]:
    """The legs flown one after the other, with their captures. A leg whose first photo would
    come less than the camera's interval_s after the previous photo starts with a hover at its
    start point (every leg starts at rest) until the camera is ready."""
    trajs, caps, t_off = [], [], 0.0
    t_last = -math.inf
    prev = legs[0].yaw if legs else 0.0
    for leg in legs:
        # the heading turns from the previous leg's end to this leg's heading (a line of
        # photos starts with its heading already set: the transit before it turned)
        yaw = np.full(len(leg.pts), math.nan)
        yaw[0] = prev
        yaw[-1] = prev + float(wrap_angle_rad(leg.yaw - prev))
        if len(leg.pts) == 2 and len(leg.at) > 1:
            yaw[0] = yaw[-1]
        lim = limits if leg.v_cap_mps is None else limits.model_copy(
            update={"v_xy_mps": min(limits.v_xy_mps, leg.v_cap_mps)})
        tr = min_jerk_through(leg.pts, None, None, None, (0, 0, 0), (0, 0, 0), lim,
                              yaw_rad=yaw, t_start_s=t_off)
        prev = float(tr.yaw(tr.duration_s))
        times = _capture_times(tr, leg.at)
        wait_s = interval_s + _INTERVAL_SLACK_S - (times[0] - t_last) if times else 0.0
        if wait_s > _INTERVAL_SLACK_S:
            trajs.append(hold(leg.pts[0], float(tr.yaw(t_off)), wait_s, t_off))
            t_off += wait_s
            tr = min_jerk_through(leg.pts, None, None, None, (0, 0, 0), (0, 0, 0), lim,
                                  yaw_rad=yaw, t_start_s=t_off)
            times = _capture_times(tr, leg.at)
        for ts in times:
            caps.append(Capture(ts, tr.position(ts), float(tr.yaw(ts)), leg.pitch))
        t_last = times[-1] if times else t_last
        trajs.append(tr)
        t_off = tr.duration_s
    out = concatenate(trajs)
    return out, caps


def _capture_times(tr: PiecewiseQuintic, at: list[float]) -> list[float]:
    """Times of the captures at fractions ``at`` of the arc length of ``tr``."""
    if not at:
        return []
    t, pos = tr.sample(0.05)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
    total = max(s[-1], 1e-9)
    return [float(np.interp(f * total, s, t)) for f in at]


def split_legs(legs: list[Leg], n: int) -> list[list[Leg]]:
    lengths = np.array([lg.length for lg in legs])
    mid = np.cumsum(lengths) - lengths / 2
    total = max(float(lengths.sum()), 1e-9)
    k = np.minimum((mid / total * n).astype(int), n - 1)
    return [[lg for lg, kk in zip(legs, k, strict=True) if kk == i] for i in range(n)]


def _starts(scene: Scene, params: PlannerParams, n: int, launch: FloatArray | None) -> FloatArray:
    from planner.scene import launch_points

    lp = launch_points(scene, n, launch)
    sf = params.safety
    return np.asarray(lp + np.column_stack([np.zeros((n, 2)), sf.start_alt_m
                                           + np.arange(n) * sf.launch_stagger_m]))


def finish_plan(scene: Scene, params: PlannerParams, launch: FloatArray, pieces: list[list[Leg]],
            kind: str, t0: float, connect: Any) -> Plan:
    from planner.mission.prep import build_recon, safe_space
    from planner.yardstick.evaluate import plan_metrics

    n = len(pieces)
    starts = _starts(scene, params, n, launch)
    vehicles: list[VehiclePlan] = []
    for i, piece in enumerate(pieces):
        legs = connect(starts[i], piece)
        tr, caps = _fly(legs, params.limits, params.search.min_capture_interval_s)
        tr, caps = _wait_for_separation(tr, caps, [v.trajectory for v in vehicles],
                                        params.safety.d_safe_m + params.safety.separation_margin_m)
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch[i].copy(), tr, caps))
    plan = Plan(origin=scene.origin, scene_path=scene.source, scene_sha256=scene.sha256,
                params=plan_params_dict(params, n_uavs=n, launch_enu=launch.tolist(),
                                        baseline=kind, **scene_reload_args(scene)),
                vehicles=vehicles, metrics={}, scene_name=scene.name)
    _, _, _, recon = build_recon(scene, params)
    for v in vehicles:
        for c in v.captures:
            recon.commit(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
    space = safe_space(scene, params)
    plan.metrics.update(plan_metrics(plan, params, space.clearance_m, float(space.error_bound_m),
                                     recon=recon))
    plan.metrics["planning_time_s"] = round(time.monotonic() - t0, 3)
    plan.metrics["baseline"] = kind
    return plan


def _wait_for_separation(tr: PiecewiseQuintic, caps: list[Capture],
                         earlier: list[PiecewiseQuintic], sep_m: float
                         ) -> tuple[PiecewiseQuintic, list[Capture]]:
    """``tr`` (and its captures) started after the shortest wait at its start point, a multiple
    of ``START_DELAY_STEP_S``, that keeps ``sep_m`` from every ``earlier`` trajectory (each held
    at its end after it ends); unchanged when none is needed. When no wait up to the earlier
    vehicles' last end time does (a conflict with a vehicle that is back), the plan is left as
    it is, with a warning: its validity check reports the conflict."""
    from planner.mission.separation import min_separation

    def ok(cand: PiecewiseQuintic) -> bool:
        return all(min_separation(cand, o)[0] >= sep_m for o in earlier)

    if not earlier or ok(tr):
        return tr, caps
    last_end = max(o.duration_s for o in earlier)
    p0, yaw0 = tr.position(0.0), float(tr.yaw(0.0))
    k = 1
    while (k - 1) * START_DELAY_STEP_S <= last_end:
        wait_s = k * START_DELAY_STEP_S
        cand = hold(p0, yaw0, wait_s).then(tr)
        if ok(cand):
            log.info("baseline: a piece waits %.0f s at its start point for separation", wait_s)
            return cand, [Capture(c.t_s + wait_s, c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
                          for c in caps]
        k += 1
    log.warning("baseline: no wait at the start point keeps %.1f m from the earlier pieces", sep_m)
    return tr, caps


def _gains(recon: Any, pos: FloatArray, h_goal: float) -> FloatArray:
    """Additive-heuristic gain of a view at pos for every direction (k,). Uses the ReconState's
    per-point terms (``ReconState.view_terms``) so that the increments are exactly eq. 5's."""
    vt = recon.view_terms(pos)
    room = np.maximum(h_goal - vt.h, 0.0)
    per = np.minimum(vt.delta_h, room) + recon.params.k7 * vt.is_new
    return np.asarray(vt.fov.astype(np.float64) @ per)


def _roadmap(cands: FloatArray, space: Any, params: PlannerParams, step: float) -> Any:
    tree = cKDTree(cands)
    pairs = tree.query_pairs(1.8 * step, output_type="ndarray")
    # every edge checked along its length (flown rest to rest it is a straight line)
    n_probes = max(EDGE_PROBES, math.ceil(1.8 * step / EDGE_PROBE_SPACING_M) + 1)
    f = np.linspace(0.0, 1.0, n_probes)[:, None, None]
    probes = cands[pairs[:, 0]][None] * (1.0 - f) + cands[pairs[:, 1]][None] * f
    clr = np.asarray(space.clearance_m(probes.reshape(-1, 3))).reshape(n_probes, -1)
    ok = clr.min(axis=0) - float(space.error_bound_m) >= (params.safety.d_clear_m
                                                          + TARGET_CLEARANCE_MARGIN_M)
    pairs = pairs[ok]
    w = np.linalg.norm(cands[pairs[:, 0]] - cands[pairs[:, 1]], axis=1)
    m = len(cands)
    g = coo_matrix((np.concatenate([w, w]), (np.concatenate([pairs[:, 0], pairs[:, 1]]),
                                             np.concatenate([pairs[:, 1], pairs[:, 0]]))),
                   shape=(m, m)).tocsr()
    return tree, g


def tsp_plan(scene: Scene, params: PlannerParams, n_uavs: int = 3,
             launch_enu: FloatArray | None = None) -> Plan:
    """Smith-style greedy views + 2-opt tour, stop at each view, split into n_uavs pieces."""
    return tsp_plans_at(scene, params, [params.recon.target_fraction], n_uavs, launch_enu)[0]


def tsp_plans_at(scene: Scene, params: PlannerParams, targets: list[float], n_uavs: int = 3,
                 launch_enu: FloatArray | None = None) -> list[Plan]:
    """One TSP plan per coverage target (``recon.target_fraction`` in (0, 1]), from ONE greedy
    selection run to the highest: the selection is sequential and seeded, so the plan at a
    target is exactly the one ``tsp_plan`` makes with that ``target_fraction`` (its views are
    the prefix up to the first view that reaches it; the test checks it). Each plan's
    ``metrics["tsp_stop"]`` says why its selection ended: "coverage target", "view cap"
    (``TSP_MAX_VIEWS``) or "no gain"; its ``planning_time_s`` counts from the start of the
    shared selection."""
    from planner.mission.prep import build_recon, safe_space
    from planner.recon.candidates import candidate_viewpoints, lattice_spacing_m
    from planner.scene import launch_points

    if not targets or not all(0.0 < t <= 1.0 for t in targets):
        raise ValueError(f"coverage targets must be shares in (0, 1], got {targets!r}")
    t0 = time.monotonic()
    launch = launch_points(scene, n_uavs, launch_enu)
    _, camera, _, recon = build_recon(scene, params)
    space = safe_space(scene, params)
    cands = np.asarray(candidate_viewpoints(scene, space, params), dtype=np.float64)
    if len(cands):
        clr = np.asarray(space.clearance_m(cands)) - float(space.error_bound_m)
        cands = cands[clr >= params.safety.d_clear_m + TARGET_CLEARANCE_MARGIN_M]
    if len(cands) == 0:
        raise PlanningError("no safe candidate viewpoint for the baseline")
    rp = params.recon
    h_goal = 2.0 / rp.k3 * math.atanh(min(rp.good_h / rp.h_max, 0.999))
    rng = np.random.default_rng(params.seed)
    yaw, pitch = camera.directions()
    views: list[tuple[int, int]] = []
    cov_after: list[float] = []  # the planner's coverage after each view
    used: set[int] = set()
    while len(views) < TSP_MAX_VIEWS and recon.coverage_fraction() < max(targets):
        pick = rng.choice(len(cands), size=min(TSP_SAMPLE, len(cands)), replace=False)
        best = (0.0, -1, -1)
        for i in pick:
            if int(i) in used:
                continue
            g = _gains(recon, cands[i], h_goal)
            k = int(np.argmax(g))
            if g[k] > best[0]:
                best = (float(g[k]), int(i), k)
        if best[1] < 0:
            break
        used.add(best[1])
        recon.commit_direction(cands[best[1]], best[2])
        views.append((best[1], best[2]))
        cov_after.append(recon.coverage_fraction())
    step = float(lattice_spacing_m(scene, params))
    tree, graph = _roadmap(cands, space, params, step)

    def route(a: FloatArray, b: FloatArray) -> FloatArray:
        s = np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / 0.5) + 1))[:, None]
        line = a + s * (b - a)
        if (np.asarray(space.clearance_m(line)) - float(space.error_bound_m)).min() \
                >= params.safety.d_clear_m + 0.5:
            return np.array([a, b])
        ia, ib = int(tree.query(a)[1]), int(tree.query(b)[1])
        _, pred = dijkstra(graph, indices=ia, return_predecessors=True)
        path = [ib]
        while path[-1] != ia and pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        mid = cands[path[::-1]]
        # the nearest nodes are kept unless they are a and b themselves (the start point is no
        # candidate: a line from it to the second node was never checked)
        inner = [q for q in mid if np.linalg.norm(q - a) > 1e-9 and np.linalg.norm(q - b) > 1e-9]
        return np.vstack([a, *inner, b]) if inner else np.array([a, b])

    def flown_clear(pts: FloatArray) -> bool:
        """The smooth curve through pts (as ``_fly`` flies a leg) keeps d_clear."""
        from planner.mission.separation import min_clearance

        tr = min_jerk_through(pts, None, None, None, (0, 0, 0), (0, 0, 0), params.limits)
        d, _ = min_clearance(tr, space.clearance_m, float(space.error_bound_m))
        return bool(d >= params.safety.d_clear_m)

    def legs_along(pts: FloatArray, yaw_rad: float, pitch_rad: float, at: list[float]
                   ) -> list[Leg]:
        """One leg through pts, or rest to rest along the checked edges where its curve would
        not keep d_clear (the last one carries the photo)."""
        if len(pts) <= 2 or flown_clear(pts):
            return [Leg(pts, yaw_rad, pitch_rad, at)]
        n = len(pts) - 1
        return [Leg(pts[k:k + 2], yaw_rad, pitch_rad, at if k == n - 1 else [])
                for k in range(n)]

    def connect(start: FloatArray, piece: list[Leg]) -> list[Leg]:
        out, cur, cur_yaw = [], start, piece[0].yaw if piece else 0.0
        for lg in piece:
            out += legs_along(route(cur, lg.pts[-1]), lg.yaw, lg.pitch, [1.0])
            cur, cur_yaw = lg.pts[-1], lg.yaw
        out += legs_along(route(cur, start), cur_yaw, 0.0, [])
        return out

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
        plan = finish_plan(scene, p_t, launch, _split_views(legs, n_uavs), "tsp", t0, connect)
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
