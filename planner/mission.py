"""The planner's outer loop (paper section 3, Figure 2): from a scene to a validated Plan.

``plan_mission`` runs:

1. preparation (``prepare``): surface samples, the safe space (clearance field), candidate
   viewpoints, visibility, the ReconState, d_ext / r_neib (small/large scene rule), c_ref;
2. rounds, until 92 % of the surface points reach h' >= 12 (ReconParams), or the total normalised
   energy (sum over vehicles of J / J_ref, planner.trajectory.normalised_energy) passes
   ``SearchParams.energy_budget`` (both tested after every search), or a round adds no viewpoint /
   no coverage (no progress), or ``max_rounds``, ``mission_time_budget_s`` (every vehicle past
   it; a vehicle past it gets no more searches) or 85 % of ``max_wall_s`` is reached. A round: the
   RLM from the current h', the task locations, the allocation (PSO, planner.allocation) from every
   vehicle's current end position and velocity direction, then for every vehicle in turn, every
   task of its sequence: one search (planner.search); its path is replaced by the minimum-jerk
   spline through the same viewpoints when that is as safe (``SearchParams.refit``), and its
   viewpoints are committed to the ReconState straight away with their best directions (so the
   next search, of this vehicle or the next, sees them); every later trajectory is checked against
   the earlier ones at the same times. A failed search leaves the vehicle braking to rest;
3. the return legs, in vehicle order: a search towards the launch point (d_end = 1.5 d_ext; it
   may capture on the way), then braking to rest and straight rest-to-rest legs to the start
   point (direct; else over the start point, then down; else up above the scene, across, down),
   each checked like the rest. Each vehicle starts at rest at
   ``start_alt_m + i * launch_stagger_m`` above its launch point and ends at rest there;
4. the yaw row (planner.mission_track: the heading equals each capture's yaw at its capture
   time, C2, within the yaw-rate limit), the Plan, and its validation
   (planner.evaluate.check_plan): a plan that breaks d_safe, d_clear or a limit raises
   PlanningError, it is never returned.

Separation: every check in the loop and the return legs keeps the planned separation
(``SafetyParams.planned_separation_m`` = d_safe + the monitor's pause margin, 8 m by default);
the final validation still only requires d_safe. Launch columns: every vehicle's column (from the
ground to its start altitude) is a keep-out cylinder of that radius for the other vehicles
during the whole mission, so take-offs, hovers after a vehicle's end, and landings cannot meet
another vehicle.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.errors import PlanningError, SceneError
from planner.evaluate import scene_reload_args
from planner.mission_track import Track
from planner.params import PlannerParams
from planner.planfile import Capture, Plan, VehiclePlan, plan_params_dict
from planner.scene import Scene
from planner.search import SearchResult, Step
from planner.search_support import (
    Keepout,
    Timeline,
    quintic_coeffs,
    stop_segments,
)
from planner.trajectory import (
    reference_jerk_energy,
)

log = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Progress = Callable[[dict[str, Any]], None]
STATS = {"refit_ok": 0, "refit_rejected": 0}  # counters for benchmarks and debugging


def launch_points(scene: Scene, n_uavs: int, launch_enu: FloatArray | None) -> FloatArray:
    """(n, 3) launch points: given, the scene's defaults, or the built-in scene's rule."""
    if launch_enu is not None:
        pts = np.asarray(launch_enu, dtype=np.float64)
    elif scene.default_launch_enu_m is not None and len(scene.default_launch_enu_m) >= n_uavs:
        pts = np.asarray(scene.default_launch_enu_m)[:n_uavs]
    else:
        from planner.scenes import SCENE_NAMES, default_launch_points

        if scene.source is not None or scene.name not in SCENE_NAMES:
            raise SceneError(f"scene {scene.name!r} has no default launch points: give "
                             f"{n_uavs} launch points in the config (fleet vehicles' launch_enu_m)")
        pts = default_launch_points(scene.name, n_uavs)
    if pts.shape != (n_uavs, 3) or not np.all(np.isfinite(pts)):
        raise SceneError(f"launch points: expected ({n_uavs}, 3) finite values, got {pts.shape}")
    return pts


def _elapsed_msg(t0: float) -> float:
    return round(time.monotonic() - t0, 3)


def plan_mission(scene: Scene, params: PlannerParams, n_uavs: int = 3,
                 launch_enu: FloatArray | None = None, seed: int | None = None,
                 progress: Progress | None = None, *,
                 vehicle_ids: list[str] | None = None) -> Plan:
    """Plan a validated multi-vehicle capture mission. See the module docstring.

    launch_enu: (n_uavs, 3) metres ENU on the ground, or None for the scene's defaults.
    seed: None uses ``params.seed``. vehicle_ids: the plan's vehicle ids (default uav1..uavN;
    the fleet matches plan vehicles to its config by id). progress(dict) gets round, coverage,
    mean_h, elapsed_s, n_views, message. Raises SceneError (bad scene / launch points),
    PlanningError (no valid plan).
    """
    from planner.allocation import allocate
    from planner.evaluate import check_plan, plan_metrics
    from planner.mission_prep import prepare, safe_start
    from planner.rlm import loss_map, n_tasks_for, select_tasks

    if not 1 <= n_uavs <= 9:
        raise PlanningError(f"the fleet must have 1 to 9 vehicles, got {n_uavs}")
    ids = [f"uav{i + 1}" for i in range(n_uavs)] if vehicle_ids is None else list(vehicle_ids)
    if len(ids) != n_uavs or len(set(ids)) != n_uavs:
        raise PlanningError(f"vehicle_ids: expected {n_uavs} distinct ids, got {ids}")
    seed = params.seed if seed is None else int(seed)
    params = params.model_copy(update={"seed": seed})
    sp = params.search
    t_start = time.monotonic()
    deadline = t_start + 0.85 * sp.max_wall_s

    def report(rnd: int, msg: str) -> None:
        log.debug(msg)
        if progress is not None:
            progress({"round": rnd, "coverage": prep.recon.coverage_fraction(),
                      "mean_h": prep.recon.mean_h_prime(), "elapsed_s": _elapsed_msg(t_start),
                      "n_views": prep.recon.n_views, "message": msg})

    prep = prepare(scene, params)
    report(0, f"prepared: {len(prep.candidates)} candidates, {prep.n_samples} surface points")
    launch = launch_points(scene, n_uavs, launch_enu)
    tracks: list[Track] = []
    for i in range(n_uavs):
        start = safe_start(prep, launch, i, ids)
        tracks.append(Track(vid=ids[i], launch=launch[i].copy(), start=start,
                            pos=start.copy()))
    keepouts = [Keepout(t.launch[:2].copy(), float(t.launch[2]) - 1.0,
                        float(t.start[2])) for t in tracks]
    search = prep.search
    d_max = prep.camera.d_max_m
    n_t = n_tasks_for(scene, params.rlm)
    task_z = float(np.median(prep.candidates[:, 2]))
    stop = ""
    rnd = 0
    for rnd in range(1, sp.max_rounds + 1):
        cov0, views0 = prep.recon.coverage_fraction(), prep.recon.n_views
        h0 = prep.recon.mean_h_prime()
        if sp.task_mode == "uniform":
            tasks_xy = _uniform_tasks(scene, n_t, np.random.default_rng([seed, rnd]))
        else:
            lm = loss_map(prep.samples, prep.recon.h_prime, params.rlm, params.recon, d_max)
            tasks_xy, _ = select_tasks(lm, n_t, d_max)
        if len(tasks_xy) == 0:
            stop = "no task left on the loss map"
            break
        tasks = np.column_stack([tasks_xy, np.full(len(tasks_xy), task_z)])
        starts = np.array([t.pos for t in tracks])
        dirs = np.array([t.vel if np.linalg.norm(t.vel) > 1e-6 else np.zeros(3) for t in tracks])
        if sp.allocation_mode == "random":
            rng = np.random.default_rng([seed, rnd, 1])
            owner = rng.integers(0, n_uavs, size=len(tasks))
            order = rng.permutation(len(tasks))
            seqs = [[int(i) for i in order if owner[i] == v] for v in range(n_uavs)]
        else:
            seqs = allocate(tasks, starts, dirs, params.allocation, seed + rnd)
        for vi, tr in enumerate(tracks):
            others = [o.timeline(params.limits) for o in tracks if o is not tr]
            kos = [k for j, k in enumerate(keepouts) if j != vi]
            for ti in seqs[vi]:
                if time.monotonic() > deadline:
                    stop = "planning wall-time budget"
                    break
                if sp.mission_time_budget_s is not None and tr.t_end >= sp.mission_time_budget_s:
                    break
                res = search.search(tr.state(), tasks_xy[ti], others, kos, deadline=deadline)
                _apply(tr, res, prep, others, kos)
                if not res.steps and not _stop(tr, prep, others, kos):
                    log.warning("%s cannot brake safely after a failed search", tr.vid)
                report(rnd, f"round {rnd}: {tr.vid} task {ti} "
                       f"{'reached' if res.reached else res.reason} ({len(res.steps)} steps, "
                       f"{res.expansions} expansions)")
                # the paper's termination tests, after every search (not only per round)
                if prep.recon.coverage_fraction() >= params.recon.target_fraction:
                    stop = f"coverage target {params.recon.target_fraction:.0%} reached"
                elif sum(t.energy(params) for t in tracks) >= sp.energy_budget:
                    stop = f"energy budget {sp.energy_budget:g} reached"
                if stop:
                    break
            if stop:
                break
        cov, energy = prep.recon.coverage_fraction(), sum(t.energy(params) for t in tracks)
        report(rnd, f"round {rnd} done: coverage {cov:.3f}, energy {energy:.1f}")
        if stop:
            break
        if cov >= params.recon.target_fraction:
            stop = f"coverage target {params.recon.target_fraction:.0%} reached"
        elif energy >= sp.energy_budget:
            stop = f"energy budget {sp.energy_budget:g} reached"
        elif prep.recon.n_views == views0 or (cov - cov0 < 1e-4
                                               and prep.recon.mean_h_prime() - h0 < 1e-3):
            stop = "no progress"
        elif (sp.mission_time_budget_s is not None
              and min(t.t_end for t in tracks) >= sp.mission_time_budget_s):
            stop = "mission time budget"
        if stop:
            break
    else:
        stop = f"max_rounds ({sp.max_rounds})"
    log.info("planning stopped after round %d: %s", rnd, stop)
    if prep.recon.n_views == 0:
        raise PlanningError("no viewpoint could be planned: every search failed (no safe, "
                            "reachable candidates within the limits)")
    for vi, tr in enumerate(tracks):
        _return_home(tr, [o.timeline(params.limits) for o in tracks if o is not tr],
                     [k for j, k in enumerate(keepouts) if j != vi], prep)
        report(rnd, f"{tr.vid}: return leg planned, mission {tr.t_end:.0f} s")
    vehicles = []
    for tr in tracks:
        caps = [Capture(t, p, y, g) for t, p, y, g in tr.captures]
        vehicles.append(VehiclePlan(tr.vid, tr.launch.copy(), tr.trajectory(), caps))
    plan = Plan(origin=scene.origin, scene_path=scene.source, scene_sha256=scene.sha256,
                params=plan_params_dict(
                    params, n_uavs=n_uavs, launch_enu=launch.tolist(), d_ext_m=search.d_ext,
                    r_neib_m=search.r_neib, c_ref=prep.c_ref, j_ref=reference_jerk_energy(
                        params.limits), **scene_reload_args(scene)),
                vehicles=vehicles, metrics={}, scene_name=scene.name)
    problems = check_plan(plan, params, prep.space.clearance_m, prep.space.error_bound_m)
    if problems:
        raise PlanningError("the planned mission is invalid: " + "; ".join(problems))
    plan.metrics.update(plan_metrics(plan, params, prep.space.clearance_m,
                                     prep.space.error_bound_m, recon=prep.recon))
    plan.metrics["planning_time_s"] = _elapsed_msg(t_start)
    plan.metrics["stop_reason"] = stop
    plan.metrics["rounds"] = rnd
    report(rnd, f"plan complete: {stop}")
    return plan


def _uniform_tasks(scene: Scene, n: int, rng: np.random.Generator) -> FloatArray:
    """Ablation "uniform tasks": n points on a regular grid over the buildings' footprint,
    shifted by a random fraction of a cell each round. (n, 2)."""
    b = np.asarray(scene.buildings_mesh.bounds if len(scene.buildings_mesh.faces)
                   else scene.bounds_m)
    span = b[1, :2] - b[0, :2]
    nx = max(1, round(math.sqrt(n * span[0] / max(span[1], 1e-9))))
    ny = max(1, math.ceil(n / nx))
    gx, gy = np.meshgrid((np.arange(nx) + rng.uniform()) / nx, (np.arange(ny) + rng.uniform())
                         / ny, indexing="ij")
    pts = b[0, :2] + np.column_stack([gx.ravel(), gy.ravel()]) * span
    return np.asarray(pts[rng.permutation(len(pts))[:n]])


def _refit_limits(params: PlannerParams) -> Any:
    """Limits of the refit's time allocation: speeds (not accelerations or yaw rate) scaled by
    ``refit_speed_fraction`` (jerk energy falls about as speed^5, so a slightly slower, smooth
    flight is much cheaper in J)."""
    f = params.search.refit_speed_fraction
    lim = params.limits
    return lim.model_copy(update={"v_xy_mps": lim.v_xy_mps * f, "v_up_mps": lim.v_up_mps * f,
                                  "v_down_mps": lim.v_down_mps * f})


def _refit(tr: Track, steps: list[Step], prep: Any, others: list[Timeline],
           kos: list[Keepout]) -> list[tuple[Any, ...]] | None:
    """The minimum-jerk trajectory (planner.trajectory.min_jerk_through, its own time allocation
    within the limits and the yaw rate) through the same points as the search's steps, from the
    track's end state, with a free end velocity; None unless it is as safe as the steps were
    (clearance, separation, keep-outs, a safe stop at its end)."""
    from planner.trajectory import TrajectoryLimitError, min_jerk_through

    pts = np.vstack([tr.pos, *[st.end_pos for st in steps]])
    caps = [st.yaw_rad if st.cand >= 0 and st.yaw_rad is not None else math.nan for st in steps]
    first = next((y for y in caps if math.isfinite(y)), 0.0)
    yaws = np.array([first if tr.yaw_cont is None else tr.yaw_cont, *caps])
    try:
        fit = min_jerk_through(pts, None, tr.vel, np.zeros(3), None, (0, 0, 0),
                               _refit_limits(prep.params), yaw_rad=yaws, t_start_s=tr.t_end)
    except (TrajectoryLimitError, ValueError):
        return None
    co = np.asarray(fit.coeffs)[:, :3, :]
    T = np.asarray(fit.T_s)
    ends = fit.t0_s + fit.T_s
    vel_end = fit.derivative(ends[-1], 1)
    safe, _, _ = prep.search.safety.check(co, T, np.asarray(fit.t0_s), others, kos)
    if not safe.all():
        return None
    sc, sT = stop_segments(pts[-1][None, :], vel_end[None, :], prep.params.limits)
    if not prep.search.safety.check(sc, sT, float(ends[-1]), others, kos)[0][0]:
        return None
    yrows = np.asarray(fit.coeffs)[:, 3, :]
    return [(co[k], float(T[k]), fit.position(ends[k]), fit.derivative(ends[k], 1), yrows[k])
            for k in range(len(T))]


def _apply(tr: Track, res: SearchResult, prep: Any, others: list[Timeline] | None = None,
           kos: list[Keepout] | None = None) -> None:
    """Append a search's path to the track (its minimum-jerk refit when that is safe, else the
    search's own segments) and commit its viewpoints to the ReconState."""
    if not res.steps:
        return
    fit = None
    if prep.params.search.refit and others is not None and kos is not None:
        fit = _refit(tr, res.steps, prep, others, kos)
    STATS["refit_ok" if fit is not None else "refit_rejected"] += 1
    committed = False
    for k, st in enumerate(res.steps):
        view = st.cand >= 0 and st.yaw_rad is not None and st.pitch_rad is not None
        cap = (float(st.yaw_rad), float(st.pitch_rad)) if view else None  # type: ignore[arg-type]
        if fit is None:
            tr.add(st.coeffs, st.T_s, st.end_pos, st.end_vel, cap, turn=True)
        else:
            co, T, pe, ve, yrow = fit[k]
            tr.add(co, T, pe, ve, cap, yaw_row=yrow)
        if view:
            assert st.yaw_rad is not None and st.pitch_rad is not None
            prep.recon.commit(st.end_pos, st.yaw_rad, st.pitch_rad)
            committed = True
    if committed:
        prep.search.invalidate()


def _leg(tr: Track, target: FloatArray, prep: Any, others: list[Timeline],
         kos: list[Keepout]) -> list[tuple[FloatArray, float, FloatArray, FloatArray]] | None:
    """A leg from the track's end state to rest at target (minimum jerk through points every
    <= 8 m of the straight line, planner.trajectory's time allocation), if safe: its segments
    as (coeffs (3, 6), T, end_pos, end_vel); None when unsafe or infeasible."""
    from planner.trajectory import TrajectoryLimitError, min_jerk_through

    dist = float(np.linalg.norm(target - tr.pos))
    if dist < 1e-3 and float(np.linalg.norm(tr.vel)) < 1e-6:
        return []
    n = max(1, math.ceil(dist / 8.0))
    pts = tr.pos + np.linspace(0.0, 1.0, n + 1)[:, None] * (target - tr.pos)
    try:
        leg = min_jerk_through(pts, None, tr.vel, np.zeros(3), (0, 0, 0), (0, 0, 0),
                               prep.params.limits, t_start_s=tr.t_end)
    except (TrajectoryLimitError, ValueError):
        return None
    co = np.asarray(leg.coeffs)[:, :3, :]
    T = np.asarray(leg.T_s)
    safe, clr, sep = prep.search.safety.check(co, T, np.asarray(leg.t0_s), others, kos)
    if not safe.all():
        log.debug("%s: leg to %s unsafe (clearance %.1f m, separation %.1f m)", tr.vid,
                  np.round(target, 1), clr.min(), sep.min())
        return None
    ends = leg.t0_s + leg.T_s
    return [(co[k], float(T[k]), leg.position(ends[k]), leg.derivative(ends[k], 1))
            for k in range(len(T))]


def _stop(tr: Track, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    """Brake to rest straight ahead (the search keeps this possible from every node when it is
    planned; a vehicle planned later may since have taken that space, so gentler, longer
    braking legs are tried too)."""
    if float(np.linalg.norm(tr.vel)) < 1e-6:
        return True
    _, T = stop_segments(tr.pos[None, :], tr.vel[None, :], prep.params.limits)
    for f in (1.0, 1.6, 2.5):
        Tf = T * f
        end = tr.pos + tr.vel * Tf[0] / 2
        cf = quintic_coeffs(tr.pos[None, :], tr.vel[None, :], np.zeros((1, 3)), end[None, :],
                            np.zeros((1, 3)), np.zeros((1, 3)), Tf)
        ok, clr, sep = prep.search.safety.check(cf, Tf, tr.t_end, others, kos)
        if ok[0]:
            tr.add(cf[0], float(Tf[0]), end, np.zeros(3))
            return True
        log.debug("%s: braking x%.1f unsafe at t %.0f (clearance %.1f m, separation %.1f m)",
                  tr.vid, f, tr.t_end, clr[0], sep[0])
    return False


def _hold(tr: Track, T_s: float, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    """Hover at rest for T_s if that is safe from the other vehicles."""
    co = np.zeros((1, 3, 6))
    co[0, :, 0] = tr.pos
    ok, _, _ = prep.search.safety.check(co, np.array([T_s]), tr.t_end, others, kos)
    if ok[0]:
        tr.add(co[0], T_s, tr.pos.copy(), np.zeros(3))
    return bool(ok[0])


def _routes(tr: Track, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    home = tr.start
    z_safe = prep.scene.top_z_m + prep.params.safety.d_clear_m + 3.0
    routes = [
        [home],
        [np.array([home[0], home[1], max(tr.pos[2], home[2])]), home],
        [np.array([tr.pos[0], tr.pos[1], max(z_safe, tr.pos[2])]),
         np.array([home[0], home[1], max(z_safe, tr.pos[2])]), home],
    ]
    for route in routes:
        n0 = tr.n_segments()
        saved = (tr.pos, tr.vel, tr.t_end)
        for target in route:
            leg = _leg(tr, target, prep, others, kos)
            if leg is None:
                break
            for co, T, pe, ve in leg:
                tr.add(co, T, pe, ve)
            tr.pos, tr.vel = target.copy(), np.zeros(3)
        else:
            return True
        tr.truncate(n0, *saved)
    return False


def _return_home(tr: Track, others: list[Timeline], kos: list[Keepout], prep: Any) -> None:
    """Plan the return to rest at the start point (see the module docstring)."""
    d_ext = prep.search.d_ext
    home = tr.start
    if np.linalg.norm(tr.pos[:2] - home[:2]) > 2 * d_ext:
        res = prep.search.search(tr.state(), home[:2], others, kos, d_end_m=1.5 * d_ext)
        _apply(tr, res, prep, others, kos)
    n0, saved = tr.n_segments(), (tr.pos, tr.vel, tr.t_end)
    if _stop(tr, prep, others, kos) and _routes(tr, prep, others, kos):
        return
    tr.truncate(n0, *saved)
    if _routes(tr, prep, others, kos):  # straight from the moving state
        return
    # another vehicle is in the way: brake, then hover in 5 s steps (each checked) and retry,
    # for up to 3 minutes
    if _stop(tr, prep, others, kos):
        for _ in range(36):
            if not _hold(tr, 5.0, prep, others, kos):
                break
            if _routes(tr, prep, others, kos):
                return
    raise PlanningError("no safe return leg to the start point from "
                        f"({tr.pos[0]:.0f}, {tr.pos[1]:.0f}, {tr.pos[2]:.0f})", vehicle_id=tr.vid)


__all__ = ["Progress", "Step", "Track", "launch_points", "plan_mission"]
