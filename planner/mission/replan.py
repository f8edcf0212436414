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
3. flies new searches (``planner.search.hybrid_astar``; planner.mission.replan_rounds) towards
   RLM tasks chosen from the coverage still missing (``planner.recon.rlm`` on a ReconState
   holding the captures taken plus every capture the remaining vehicles will take), allocated
   among the remaining vehicles by the PSO of ``planner.alloc.allocation``, interleaved as in
   ``planner.mission.outer_loop`` (the vehicle whose plan ends earliest goes next), until the
   full plan's coverage is reached again, or a budget ends (``max_rounds``,
   ``max_expansions_total``, ``max_added_time_s``), or a round makes no progress;
4. flies the return legs (``planner.mission.legs.return_home``).

The camera's interval (``search.min_capture_interval_s``) counts across the cut: every track
starts with the time of the vehicle's last photo at or before the splice
(``replan_legs.last_photo_before_s``: its plan's captures there, which the spliced plan keeps,
and ``done``) as ``Track.t_prior_capture_s``, so the searches' first new photo is spaced from it
(refit, planner.traj.capture_spacing) or flown through (planner.mission.legs).

Every search, bridge and leg keeps the planned separation from the other remaining vehicles and
from every keep-out (launch columns and the dropped vehicles' columns). The result is then
checked on its own (planner.mission.replan_result.validate: exact pairwise separation from the
splice time, clearance, limits, keep-out distance, continuity at the splice): a failing re-plan
raises ``ReplanError``, it is never returned. Figures: the added mission time and the coverage
of the full plan, without a re-plan (captures taken plus the remaining vehicles' own plans) and
with it (``ReplanResult``); coverage is the planner's own (h' >= good_h on the planner's
samples), captures taken included.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from planner.arrays import FloatArray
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
    last_photo_before_s,
    splice,
)
from planner.mission.replan_result import ReplanError, ReplanResult, validate
from planner.mission.replan_rounds import return_order, search_rounds
from planner.mission.track import Track
from planner.params import ReplanParams
from planner.search.kernels import Keepout

log = logging.getLogger(__name__)


def warm_imports() -> None:
    """Import what a re-plan uses (scipy.signal and pyswarms take seconds the first time) and
    load the search's compiled kernels (numba's first calls: ~0.25 s in a fresh process, on
    the re-plan's critical path otherwise; planner.search.kernel_warmup): call it where the
    scene is prepared, before a vehicle drops out."""
    import planner.alloc.allocation as alloc
    import planner.mission.legs
    import planner.recon.rlm  # noqa: F401
    from planner.params import VehicleLimits
    from planner.search.kernel_warmup import warm_kernels

    alloc._contain_pyswarms_logging()  # allocate imports pyswarms after this, on first use
    import pyswarms  # noqa: F401

    warm_kernels(VehicleLimits())  # the kernels' types, not the limits' values, are loaded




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
        launch_kos = {vid: Keepout.launch_column(np.asarray(v.launch_enu, float),
                                                 v.trajectory.position(0.0))
                      for vid, v in vps.items()}
        drop_kos = list(keepouts)
        tracks: dict[str, Track] = {}
        kept: dict[str, float] = {}
        # the last photo each keeps before the cut: its new photos are spaced from it
        prior = {vid: last_photo_before_s(vps[vid], done.get(vid, ()), ts) for vid in ids}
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
            tracks[vid] = _kept_track(vp, (p, v, a), ts, t_keep, prior[vid])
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
                tr = _kept_track(vp, st, ts, t_keep, prior[vid])  # type: ignore[arg-type]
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
        expansions, stop = search_rounds(tracks, prep, others_of, kos_of, cov_full, end_before, rp)
        for vid in return_order(tracks, prep, others_of, kos_of):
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
        prep.search.close()  # its worker thread ends with the call (planner.search.gain_ahead)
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
    validate(res, new_parts, states, prep, drop_kos, launch_kos)
    res.compute_s, res.compute_cpu_s = time.monotonic() - t_wall, time.process_time() - t_cpu
    log.info("re-plan of %s at t = %.1f s: coverage %.3f (without %s, full %.3f), "
             "%+.0f s, %s", ", ".join(ids), ts, cov_reach, cov_without, cov_full,
             res.added_time_s, stop)
    return res


def _track_caps(tr: Track) -> list[Capture]:
    return [Capture(t, p, y, g) for t, p, y, g in tr.captures]


__all__ = ["full_coverage", "replan", "warm_imports"]
