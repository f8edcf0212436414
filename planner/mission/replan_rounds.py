"""The new searches of a re-plan (planner.mission.replan, step 3 and 4): rounds of RLM tasks
chosen from the coverage still missing, allocated among the remaining vehicles by the PSO and
flown as interleaved searches (planner.mission.outer_loop's loop, on the remaining vehicles
only) until a goal or a budget ends them (``search_rounds``), then every vehicle's return leg,
a blocked one retried after the others (``return_order``).

As in the outer loop, a task whose search appends nothing to its vehicle (no path, or no prefix
of it ends where the vehicle can hover safely: ``apply_search`` returns 0) is offered in the
same round to the nearest other remaining vehicle that has not tried it, is not stuck and is
not past the re-plan's added-time budget (planner.mission.balance.hand_over). Without it the
task was dropped for the round, the next round's allocation gave it to the same vehicle, the
same search appended nothing again, and the re-plan stopped on "no progress" while another
vehicle could still have served it."""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from planner.errors import PlanningError
from planner.mission.replan_result import ReplanError
from planner.mission.track import Track
from planner.params import ReplanParams

log = logging.getLogger(__name__)


def search_rounds(tracks: dict[str, Track], prep: Any, others_of: Any, kos_of: Any, cov_goal: float,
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
    from planner.mission.balance import hand_over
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
        queues = [list(q) for q in seqs]  # per vehicle of ``ids``, its remaining tasks
        stuck: set[int] = set()  # vehicles whose last search found no path
        tried: dict[int, set[int]] = {}  # task -> vehicles whose search appended nothing
        while any(queues):
            vi = min((j for j in range(len(ids)) if queues[j]), key=lambda j: tracks[ids[j]].t_end)
            vid = ids[vi]
            tr, ti = tracks[vid], queues[vi].pop(0)
            if expansions >= rp.max_expansions_total:
                return expansions, f"re-plan work budget ({rp.max_expansions_total} expansions)"
            if tr.t_end >= end_before + rp.max_added_time_s:
                queues[vi] = []
                continue
            others, kos = others_of(vid), kos_of(vid)
            left = rp.max_expansions_total - expansions  # no search beyond the work budget
            if left < prep.search.sp.max_expansions:
                prep.search.sp = prep.search.sp.model_copy(update={"max_expansions": left})
            res = prep.search.search(tr.state(), tasks_xy[ti], others, kos)
            expansions += res.expansions
            if apply_search(tr, res, prep, others, kos):
                stuck.discard(vi)
            else:  # nothing appended: another vehicle may serve the task (module docstring)
                tried.setdefault(ti, set()).add(vi)
                late = {j for j, v in enumerate(ids)
                        if tracks[v].t_end >= end_before + rp.max_added_time_s}
                taker = hand_over(queues, ti, [tracks[v].pos for v in ids], tasks,
                                  stuck | tried[ti] | late)
                if taker is not None:
                    log.debug("%s: re-plan task %d handed over to %s", vid, ti, ids[taker])
                if not res.steps:  # no path at all: brake, hover, then try again
                    stuck.add(vi)
                    if brake(tr, prep, others, kos):
                        hold(tr, params.search.stuck_wait_s, prep, others, kos)
            if prep.recon.coverage_fraction() >= goal:
                return expansions, "coverage of the full plan reached"
        idle = idle + 1 if prep.recon.n_views == views0 else 0
        if idle >= params.search.no_progress_rounds:
            return expansions, "no progress"
    return expansions, f"max_rounds ({rp.max_rounds})"


def return_order(tracks: dict[str, Track], prep: Any, others_of: Any, kos_of: Any) -> list[str]:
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


__all__ = ["return_order", "search_rounds"]
