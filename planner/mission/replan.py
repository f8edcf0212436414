"""Re-planning the remaining vehicles when one drops out of a mission (issue 14, part 2).

``replan(plan, prep, done, states, t_splice_s, dropped, keepouts, rp)`` is pure and synchronous
(the daemon runs it in its planning worker, ``fly`` in a thread). Inputs: the plan being flown,
the plan's prepared scene (``planner.mission.prep.prepare``), the captures already taken (or due
before the splice) per vehicle, every remaining vehicle's predicted state at the splice time
(position, velocity, acceleration in the trajectory's own time: what the setpoint stream
commands there), the dropped vehicles and their keep-out columns (``search_support.Keepout``:
its last known position down to the ground, ``ReplanParams.keepout_top_margin_m`` above).

Per remaining vehicle the new trajectory starts exactly at its predicted state and:

1. keeps its own planned path up to its last own capture, but only until
   ``keep_brake_margin_s`` before the path would come within the planned separation of a
   keep-out (the kept pieces of two vehicles were separated in the plan, at the same times);
2. leaves it at a knot through a C2 bridge (one quintic from the path's position, velocity and
   acceleration there to the same velocity at zero acceleration), checked like a search step;
3. flies new searches (``planner.search.hybrid_astar``) towards RLM tasks chosen from the coverage
still
   missing (``planner.recon.rlm`` on a ReconState holding the captures taken plus every capture the
   remaining vehicles will take), allocated among the remaining vehicles by the PSO of
   ``planner.alloc.allocation``, interleaved as in ``planner.mission.outer_loop`` (the vehicle
   whose plan ends
   earliest goes next), until the full plan's coverage is reached again, or a budget ends
   (``max_rounds``, ``max_expansions_total``, ``max_added_time_s``), or a round makes no progress;
4. flies the return legs (``planner.mission.legs.return_home``).

Every search, bridge and leg keeps the planned separation from the other remaining vehicles and
from every keep-out (launch columns and the dropped vehicles' columns). The result is then
checked on its own (exact pairwise separation from the splice time, clearance, limits, keep-out
distance, continuity at the splice): a failing re-plan raises ``ReplanError``, it is never
returned. Figures: the added mission time and the coverage of the full plan, without a re-plan
(captures taken plus the remaining vehicles' own plans) and with it (``ReplanResult``); coverage
is the planner's own (h' >= good_h on the planner's samples), captures taken included.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlanningError
from planner.io.planfile import Capture, Plan
from planner.mission.replan_base import (
    ReplanBase,
    View,
    chain_index,
    full_coverage,
    reference_start_state,
)
from planner.mission.replan_legs import (
    _brake_from,
    _bridge,
    _conflict_s,
    _keep_until,
    _kept_track,
    _own_end_s,
    splice,
)
from planner.mission.separation import min_clearance, min_separation
from planner.mission.track import Track
from planner.params import ReplanParams
from planner.search.kernels import Keepout
from planner.traj.trajectory import PiecewiseQuintic

log = logging.getLogger(__name__)
CONTINUITY_TOL = 1e-6  # metres, m/s, m/s^2: "exactly" at the splice


class ReplanError(PlanningError):
    """No safe re-plan (the fleet keeps today's behaviour: it pauses)."""


@dataclass
class ReplanResult:
    """New trajectories of the remaining vehicles; every one equals the old plan before
    ``t_splice_s`` and starts exactly at the predicted state there (``splice``)."""

    t_splice_s: float
    trajectories: dict[str, PiecewiseQuintic]  # whole trajectory, old before the splice
    captures: dict[str, list[Capture]]  # every capture of the vehicle after the splice
    end_before_s: float  # mission end of the plan (all vehicles)
    end_after_s: float
    coverage_full: float  # the full fleet's plan
    coverage_without: float | None  # taken + the remaining vehicles' own plans (if asked)
    coverage_reachable: float  # with the re-plan
    coverage_done: float | None  # captures taken (or due before the splice) only (if asked)
    new_captures: dict[str, int]
    kept_until_s: dict[str, float]
    min_separation_m: float
    min_keepout_m: float
    min_clearance_m: float
    expansions: int
    compute_s: float
    stop_reason: str
    dropped: list[str] = field(default_factory=list)
    compute_cpu_s: float = 0.0  # CPU time of the process that made it (compute_s: wall)

    @property
    def added_time_s(self) -> float:
        return self.end_after_s - self.end_before_s

    def summary(self) -> dict[str, Any]:
        """JSON-ready figures (events, status)."""
        r = 3
        return {"t_splice_s": round(self.t_splice_s, r),
                "added_time_s": round(self.added_time_s, 1),
                "end_before_s": round(self.end_before_s, 1),
                "end_after_s": round(self.end_after_s, 1),
                "coverage_full": round(self.coverage_full, 4),
                "coverage_without": None if self.coverage_without is None
                else round(self.coverage_without, 4),
                "coverage_reachable": round(self.coverage_reachable, 4),
                "coverage_done": None if self.coverage_done is None
                else round(self.coverage_done, 4),
                "new_captures": dict(self.new_captures),
                "kept_until_s": {k: round(v, 2) for k, v in self.kept_until_s.items()},
                "min_separation_m": round(self.min_separation_m, 2),
                "min_keepout_m": round(self.min_keepout_m, 2),
                "min_clearance_m": round(self.min_clearance_m, 2),
                "expansions": self.expansions, "compute_s": round(self.compute_s, 2),
                "compute_cpu_s": round(self.compute_cpu_s, 2),
                "stop_reason": self.stop_reason, "dropped": list(self.dropped),
                "vehicles": sorted(self.trajectories)}


def warm_imports() -> None:
    """Import what a re-plan uses (scipy.signal and pyswarms take seconds the first time):
    call it where the scene is prepared, before a vehicle drops out."""
    import planner.alloc.allocation as alloc
    import planner.mission.legs
    import planner.recon.rlm  # noqa: F401

    alloc._contain_pyswarms_logging()  # allocate imports pyswarms after this, on first use
    import pyswarms  # noqa: F401




def replan(plan: Plan, prep: Any, done: Mapping[str, Sequence[Any]],
           states: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]], t_splice_s: float,
           dropped: Sequence[str], keepouts: Sequence[Keepout], rp: ReplanParams | None = None,
           coverage_full: float | None = None, base: ReplanBase | None = None) -> ReplanResult:
    """Re-plan the vehicles of ``states`` (see the module docstring). done: per vehicle, the
    captures (objects with pos_enu, yaw_rad, gimbal_pitch_rad) taken or due before the splice;
    states: per remaining vehicle (pos, vel, acc) (3,) each at ``t_splice_s``, trajectory time.
    coverage_full: the full plan's coverage (``full_coverage``; computed when None: a commit of
    every capture, seconds on a large plan). base: the plan's ``ReplanBase``
    (planner.mission.replan_base, made from ``prep`` when the flight starts): its coverage_full
    and its chains make the start state fast; without it the start state is committed one view
    at a time (the same state). Raises ReplanError. ``prep``'s ReconState is left as it was (the
    re-plan works on a copy)."""
    rp = rp or ReplanParams()
    t_wall, t_cpu = time.monotonic(), time.process_time()
    ts = float(t_splice_s)
    params = prep.params
    sep = params.safety.planned_separation_m
    vps = {str(v.id): v for v in plan.vehicles}
    ids = [vid for vid in vps if vid in states]
    if not ids:
        raise ReplanError("no remaining vehicle to re-plan")
    unknown = [v for v in list(states) + list(dropped) if v not in vps]
    if unknown:
        raise ReplanError(f"vehicles not in the plan: {', '.join(unknown)}")
    end_before = max(float(v.trajectory.duration_s) for v in plan.vehicles)
    if coverage_full is None:
        coverage_full = base.coverage_full if base is not None else full_coverage(plan, prep)
    cov_full = float(coverage_full)
    pristine = prep.recon
    done_views = [(str(vid), c) for vid, caps in done.items() for c in caps]
    order = {} if base is not None else chain_index(plan, dropped)

    def start_state(views: list[View]) -> Any:  # a new ReconState holding exactly these views
        if base is not None:
            return base.start_state(dropped, views)
        return reference_start_state(pristine, order, views)

    cov_done = (float(start_state(done_views).coverage_fraction()) if rp.coverage_done
                else None)
    cov_without = None
    if rp.coverage_without:
        own_after = [(vid, c) for vid in ids for c in vps[vid].captures if float(c.t_s) > ts]
        cov_without = float(start_state(done_views + own_after).coverage_fraction())
    try:
        launch_kos = {vid: Keepout(np.asarray(v.launch_enu, float)[:2].copy(),
                                   float(v.launch_enu[2]) - 1.0,
                                   float(v.trajectory.position(0.0)[2]))
                      for vid, v in vps.items()}
        drop_kos = list(keepouts)
        tracks: dict[str, Track] = {}
        kept: dict[str, float] = {}
        for vid in ids:
            vp = vps[vid]
            traj = vp.trajectory
            p, v, a = (np.asarray(x, dtype=np.float64) for x in states[vid])
            on_plan = ts <= traj.duration_s and all(
                float(np.max(np.abs(np.asarray(x) - y))) <= 1e-6 for x, y in
                zip((traj.position(ts), traj.derivative(ts, 1), traj.derivative(ts, 2)),
                    (p, v, a), strict=True))
            t_keep = ts
            if on_plan:
                limit = min(_own_end_s(vp), _conflict_s(traj, ts, _own_end_s(vp), drop_kos, sep)
                            - rp.keep_brake_margin_s)
                t_keep = _keep_until(traj, ts, limit)
            tracks[vid] = _kept_track(vp, (p, v, a), ts, t_keep)
            kept[vid] = t_keep

        def others_of(vid: str) -> list[Any]:
            return [o.timeline(params.limits) for k, o in tracks.items() if k != vid]

        def kos_of(vid: str) -> list[Keepout]:
            return [k for j, k in launch_kos.items() if j != vid] + drop_kos

        for vid in ids:  # off the kept path: at its end, else at an earlier knot of it
            vp, st = vps[vid], tuple(np.asarray(x, dtype=np.float64) for x in states[vid])
            knots = vp.trajectory.knot_times_s()
            tries = [kept[vid], *sorted((float(k) for k in knots
                                         if ts < k < kept[vid]), reverse=True)]
            tries = tries[:rp.leave_tries] + ([ts] if ts not in tries[:rp.leave_tries] else [])
            for t_keep in tries:
                tr = _kept_track(vp, st, ts, t_keep)  # type: ignore[arg-type]
                acc = vp.trajectory.derivative(t_keep, 2) if t_keep > ts else st[2]
                if _bridge(tr, acc, prep, others_of(vid), kos_of(vid), rp) or \
                        _brake_from(tr, acc, prep, others_of(vid), kos_of(vid), rp):
                    tracks[vid], kept[vid] = tr, t_keep
                    break
            else:
                raise ReplanError(f"{vid}: no safe way off its path between t = {ts:.1f} and "
                                  f"{kept[vid]:.1f} s", vehicle_id=vid)
        # the captures taken and those kept on the own paths (no search has run yet)
        prep.recon = prep.search.recon = start_state(
            done_views + [(vid, c) for vid, tr in tracks.items() for c in _track_caps(tr)])
        prep.search.invalidate()
        expansions, stop = _rounds(tracks, prep, others_of, kos_of, cov_full, end_before, rp)
        for vid in _return_order(tracks, prep, others_of, kos_of):
            log.debug("%s: return planned, ends %.0f s", vid, tracks[vid].t_end)
            tr = tracks[vid]
            if not tr.T:  # nothing to fly (at rest where it is): hover there 1 s
                c = np.zeros((3, 6))
                c[:, 0] = tr.pos
                tr.add(c, 1.0, tr.pos.copy(), np.zeros(3), yaw_row=np.array(
                    [float(tr.yaw_cont or 0.0), 0, 0, 0, 0, 0]))
        cov_reach = float(prep.recon.coverage_fraction())
    finally:
        prep.recon = prep.search.recon = pristine
        prep.search.invalidate()
    new_parts = {vid: tr.trajectory() for vid, tr in tracks.items()}
    res = ReplanResult(
        t_splice_s=ts, trajectories={vid: splice(vps[vid].trajectory, t, ts)
                                     for vid, t in new_parts.items()},
        captures={vid: [Capture(t, p, y, g) for t, p, y, g in tr.captures]
                  for vid, tr in tracks.items()},
        end_before_s=end_before, end_after_s=max(t.duration_s for t in new_parts.values()),
        coverage_full=cov_full, coverage_without=cov_without, coverage_reachable=cov_reach,
        coverage_done=cov_done,
        new_captures={vid: sum(1 for c in tr.captures if c[0] > kept[vid])
                      for vid, tr in tracks.items()},
        kept_until_s=kept, min_separation_m=math.inf, min_keepout_m=math.inf,
        min_clearance_m=math.inf, expansions=expansions, compute_s=0.0, stop_reason=stop,
        dropped=list(dropped))
    _validate(res, new_parts, states, prep, drop_kos, launch_kos)
    res.compute_s, res.compute_cpu_s = time.monotonic() - t_wall, time.process_time() - t_cpu
    log.info("re-plan of %s at t = %.1f s: coverage %.3f (without %s, full %.3f), "
             "%+.0f s, %s", ", ".join(ids), ts, cov_reach, cov_without, cov_full,
             res.added_time_s, stop)
    return res


def _track_caps(tr: Track) -> list[Capture]:
    return [Capture(t, p, y, g) for t, p, y, g in tr.captures]


def _rounds(tracks: dict[str, Track], prep: Any, others_of: Any, kos_of: Any, cov_goal: float,
            end_before: float, rp: ReplanParams) -> tuple[int, str]:
    """Rounds of RLM tasks, allocation and interleaved searches (planner.mission.outer_loop's loop,
    on
    the remaining vehicles only). Returns (expansions, stop reason)."""
    from planner.recon.rlm import n_tasks_for

    params = prep.params
    goal = min(cov_goal, params.recon.target_fraction)
    ids = list(tracks)
    n_t = n_tasks_for(prep.scene, params.rlm)
    task_z = float(np.median(prep.candidates[:, 2]))
    sp0 = prep.search.sp
    if rp.search_max_expansions is not None:
        prep.search.sp = sp0.model_copy(update={"max_expansions": rp.search_max_expansions})
    try:
        return _round_loop(tracks, prep, others_of, kos_of, goal, end_before, rp, ids, n_t,
                           task_z)
    finally:
        prep.search.sp = sp0


def _round_loop(tracks: dict[str, Track], prep: Any, others_of: Any, kos_of: Any, goal: float,
                end_before: float, rp: ReplanParams, ids: list[str], n_t: int, task_z: float
                ) -> tuple[int, str]:
    from planner.alloc.allocation import allocate
    from planner.mission.legs import apply_search, brake, hold
    from planner.recon.rlm import loss_map, select_tasks

    params = prep.params
    expansions = 0
    idle = 0  # consecutive rounds without a new view (planner.mission.outer_loop's rule)
    for rnd in range(1, rp.max_rounds + 1):
        if prep.recon.coverage_fraction() >= goal:
            return expansions, "coverage of the full plan reached"
        views0 = prep.recon.n_views
        lm = loss_map(prep.samples, prep.recon.h_prime, params.rlm, params.recon,
                      prep.camera.d_max_m)
        tasks_xy, _ = select_tasks(lm, n_t, prep.camera.d_max_m)
        if len(tasks_xy) == 0:
            return expansions, "no task left on the loss map"
        tasks = np.column_stack([tasks_xy, np.full(len(tasks_xy), task_z)])
        starts = np.array([tracks[v].pos for v in ids])
        dirs = np.array([tracks[v].vel for v in ids])
        seqs = allocate(tasks, starts, dirs, params.allocation, params.seed + 7919 + rnd)
        queues = {vid: list(q) for vid, q in zip(ids, seqs, strict=True)}
        while any(queues.values()):
            vid = min((v for v in ids if queues[v]), key=lambda v: tracks[v].t_end)
            tr, ti = tracks[vid], queues[vid].pop(0)
            if expansions >= rp.max_expansions_total:
                return expansions, f"re-plan work budget ({rp.max_expansions_total} expansions)"
            if tr.t_end >= end_before + rp.max_added_time_s:
                queues[vid] = []
                continue
            others, kos = others_of(vid), kos_of(vid)
            left = rp.max_expansions_total - expansions  # no search beyond the work budget
            if left < prep.search.sp.max_expansions:
                prep.search.sp = prep.search.sp.model_copy(update={"max_expansions": left})
            res = prep.search.search(tr.state(), tasks_xy[ti], others, kos)
            expansions += res.expansions
            apply_search(tr, res, prep, others, kos)
            if not res.steps and brake(tr, prep, others, kos):
                hold(tr, params.search.stuck_wait_s, prep, others, kos)
            if prep.recon.coverage_fraction() >= goal:
                return expansions, "coverage of the full plan reached"
        idle = idle + 1 if prep.recon.n_views == views0 else 0
        if idle >= params.search.no_progress_rounds:
            return expansions, "no progress"
    return expansions, f"max_rounds ({rp.max_rounds})"


def _return_order(tracks: dict[str, Track], prep: Any, others_of: Any, kos_of: Any) -> list[str]:
    """The return legs of every track (a blocked one retried after the others)."""
    from planner.mission.legs import return_home

    pending, out = list(tracks), []
    while pending:
        failed: list[str] = []
        err: PlanningError | None = None
        for vid in pending:
            try:
                return_home(tracks[vid], others_of(vid), kos_of(vid), prep)
                out.append(vid)
            except PlanningError as e:
                failed.append(vid)
                err = e
        if len(failed) == len(pending):
            raise ReplanError(f"no safe return: {err}", vehicle_id=failed[0])
        pending = failed
    return out


def _validate(res: ReplanResult, parts: dict[str, PiecewiseQuintic],
              states: Mapping[str, tuple[FloatArray, FloatArray, FloatArray]], prep: Any,
              drop_kos: Sequence[Keepout], launch_kos: dict[str, Keepout]) -> None:
    """The re-plan on its own: continuity at the splice, limits, separation (exact, from the
    splice on), keep-out distance, clearance. Raises ReplanError naming what fails."""
    sf = prep.params.safety
    need = sf.d_safe_m + sf.separation_margin_m
    problems: list[str] = []
    ts = res.t_splice_s
    for vid, t in parts.items():
        got = (t.position(ts), t.derivative(ts, 1), t.derivative(ts, 2))
        for name, g, w in zip(("position", "velocity", "acceleration"), got, states[vid],
                              strict=True):
            jump = float(np.max(np.abs(np.asarray(g) - np.asarray(w))))
            if jump > CONTINUITY_TOL:
                problems.append(f"{vid}: {name} jumps by {jump:.2e} at the splice")
        problems += [f"{vid}: {p}" for p in t.check_limits(prep.params.limits, rtol=1e-3)]
        vmax = max(t.max_speed_mps(), 1e-3)
        n = max(2, math.ceil(vmax * (t.duration_s - ts) / 0.1) + 1)
        pts = t.position(np.linspace(ts, t.duration_s, n))
        kos = list(drop_kos) + [k for j, k in launch_kos.items() if j != vid]
        dk = float(np.min([k.distance(pts) for k in kos])) if kos else math.inf
        res.min_keepout_m = min(res.min_keepout_m, dk)
        if dk < need:
            problems.append(f"{vid}: {dk:.2f} m from a keep-out column (< {need:g} m)")
        clr = min_clearance(t, prep.space.clearance_m, float(prep.space.error_bound_m),
                            t_start_s=ts).d_min_m
        res.min_clearance_m = min(res.min_clearance_m, clr)
        if clr < sf.d_clear_m - 0.1:
            problems.append(f"{vid}: clearance {clr:.2f} m < d_clear {sf.d_clear_m:g} m")
    ids = sorted(parts)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            d = min_separation(parts[a], parts[b], t_start_s=ts).d_min_m
            res.min_separation_m = min(res.min_separation_m, d)
            if d < need:
                problems.append(f"{a}-{b}: {d:.2f} m apart (< d_safe + margin {need:g} m)")
    if problems:
        raise ReplanError("the re-plan is not safe: " + "; ".join(problems))


__all__ = ["ReplanError", "ReplanResult", "full_coverage", "replan", "warm_imports"]
