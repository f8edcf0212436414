"""The planner's outer loop (paper section 3, Figure 2): from a scene to a validated Plan.

``plan_mission`` runs:

1. preparation (``prepare``): surface samples, the safe space (clearance field), candidate
   viewpoints, visibility, the ReconState, d_ext / r_neib (small/large scene rule), c_ref;
2. rounds, until 92 % of the surface points reach h' >= 12 (ReconParams; on a tall scene also 92 %
   of the structure's own points, planner.recon.tasks3d.stop_coverage; with ``recon.group_stop``
   also every surface group, planner.mission.group_rule, whose tasks then replace the RLM's;
   with ``recon.overshoot_time_fraction``, then on, RLM tasks again, until the longest
   vehicle's mission time is (1 + it) x what it was when that first held), or
   the total normalised energy (sum over vehicles of J / J_ref,
   planner.traj.trajectory.normalised_energy) passes ``SearchParams.energy_budget`` (both
   tested after every search), or ``no_progress_rounds`` consecutive rounds add no viewpoint /
   no coverage (no progress), or ``max_rounds``,
   ``mission_time_budget_s`` (every vehicle past it; a vehicle past it gets no more searches),
   the work budget ``max_expansions_total`` (search expansions over the run, checked before each
   search, so a seed gives the same plan at any load) or, only when set, 85 % of the optional
   wall-time cap ``max_wall_s`` is reached. A round (its work list: planner.mission.round_tasks):
   the RLM from the current h', the task locations (on a tall scene with heights, one loss map per
   height layer: planner.recon.tasks3d), the allocation (PSO, planner.alloc.allocation) from every
   vehicle's current end position and velocity direction, then the searches
   (planner.search.hybrid_astar), one
   per task of each vehicle's sequence, interleaved: the vehicle whose plan ends earliest goes
   next, and one more than ``balance_slack_s`` ahead of the earliest other drops the rest of its
   round (the next round's RLM re-localises those tasks), a task whose search gives its vehicle
   nothing goes to the nearest other vehicle (planner.mission.balance.hand_over), and on tall
   scenes one whose tasks
   are used up takes a queued task of a vehicle whose plan ends later (planner.mission.balance,
   ``work_stealing``), so the mission times stay level (the target is the *maximum* mission
   time). Each search's path is appended by
   planner.mission.legs.apply_search (refit, mid-segment captures, commits to the ReconState
   straight away, so the next search sees them); every later trajectory is checked against the
   earlier ones at the same times. A failed search (no path) leaves the vehicle braking to
   rest and hovering ``stuck_wait_s`` (if safe) before its next try; a path of which no prefix
   ends where the vehicle can hover safely leaves the vehicle as it was, and neither counts as
   a search made (``no_progress_rounds``);
3. (steps 3-5: planner.mission.plan_assembly) the return legs (planner.mission.legs.return_home),
   in vehicle order; a vehicle whose return
   is blocked is retried after the others have returned. Each vehicle starts at rest at
   ``start_alt_m + i * launch_stagger_m`` above its launch point and ends at rest there;
   then, with ``SearchParams.prune_captures``, the redundant photos are removed
   (planner.mission.prune_captures; the trajectories stay, the plan's coverage is recomputed);
4. with a battery (``params.battery``), the split into sorties (planner.mission.sorties);
5. the yaw row (planner.mission.track: the heading equals each capture's yaw at its capture
   time, C2, within the yaw-rate limit), the Plan, and its validation
   (planner.yardstick.evaluate.check_plan): a plan that breaks d_safe, d_clear or a limit raises
   PlanningError, it is never returned. A plan whose coverage stops short of the target
   (whatever stopped it: a budget, no progress, ``max_rounds``) is returned marked incomplete
   (``Plan.completion``, written in the plan file), with the stop reason.

Separation: every check in the loop and the return legs keeps the planned separation
(``SafetyParams.planned_separation_m`` = d_safe + the monitor's pause margin, 8 m by default);
the final validation still only requires d_safe. Launch columns: every vehicle's column (from the
ground to its start altitude) is a keep-out cylinder of that radius for the other vehicles
during the whole mission, so take-offs, hovers after a vehicle's end, and landings cannot meet
another vehicle.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from contextlib import ExitStack
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlanningError
from planner.io.planfile import Plan
from planner.mission.gc_hold import FrozenBefore
from planner.mission.legs import apply_search, brake, hold
from planner.mission.plan_assembly import LoopOutcome, assemble_plan, elapsed_s, return_legs
from planner.mission.round_tasks import round_sequences, round_task_points
from planner.mission.track import Track
from planner.params import PlannerParams
from planner.scene.launch import launch_points
from planner.scene.scene import Scene
from planner.search.kernels import Keepout
from planner.search.search_types import Step

log = logging.getLogger(__name__)

Progress = Callable[[dict[str, Any]], None]


def plan_mission(scene: Scene, params: PlannerParams, n_uavs: int = 3,
                 launch_enu: FloatArray | None = None, seed: int | None = None,
                 progress: Progress | None = None, *,
                 vehicle_ids: list[str] | None = None) -> Plan:
    """Plan a validated multi-vehicle capture mission. See the module docstring.
    ``_plan_mission`` does the work; what it owns (the PathSearch's worker thread,
    planner.search.gain_ahead) ends with the call, also when it raises.

    launch_enu: (n_uavs, 3) metres ENU on the ground, or None for the scene's defaults.
    seed: None uses ``params.seed``. vehicle_ids: the plan's vehicle ids (default uav1..uavN;
    the fleet matches plan vehicles to its config by id). progress(dict) gets round, coverage,
    mean_h, elapsed_s, n_views, message. Raises SceneError (bad scene / launch points),
    PlanningError (no valid plan).
    """
    with ExitStack() as owned:
        # the objects that exist before the call are not walked by the collector during it
        # (planner.mission.gc_hold): the same plan, less time collecting
        owned.enter_context(FrozenBefore())
        return _plan_mission(scene, params, n_uavs, launch_enu, seed, progress, vehicle_ids,
                             owned)


def _plan_mission(scene: Scene, params: PlannerParams, n_uavs: int,
                  launch_enu: FloatArray | None, seed: int | None, progress: Progress | None,
                  vehicle_ids: list[str] | None, owned: ExitStack) -> Plan:
    """``plan_mission``'s work; ``owned`` closes the PathSearch when the call ends."""
    from planner.mission.balance import hand_over, steal_rule, steal_task
    from planner.mission.group_rule import group_rule
    from planner.mission.prep import prepare, safe_start
    from planner.recon.candidates import lattice_spacing_m
    from planner.recon.rlm import n_tasks_for
    from planner.recon.tasks3d import stop_coverage, tall_layers
    from planner.search.kernel_warmup import KernelWarmup

    if not 1 <= n_uavs <= 9:
        raise PlanningError(f"the fleet must have 1 to 9 vehicles, got {n_uavs}")
    ids = [f"uav{i + 1}" for i in range(n_uavs)] if vehicle_ids is None else list(vehicle_ids)
    if len(ids) != n_uavs or len(set(ids)) != n_uavs:
        raise PlanningError(f"vehicle_ids: expected {n_uavs} distinct ids, got {ids}")
    seed = params.seed if seed is None else int(seed)
    params = params.model_copy(update={"seed": seed})
    sp = params.search
    if sp.prune_fresh_density_per_m2 is not None:  # before the planning, not after it
        from planner.mission.prune_samples import fresh_seed

        fresh_seed(params)  # ValueError on the held-out yardstick's seed
    t_start = time.monotonic()
    deadline = None if sp.max_wall_s is None else t_start + 0.85 * sp.max_wall_s
    expansions = 0  # the work budget: search expansions over the whole run

    def report(rnd: int, msg: str) -> None:
        log.debug(msg)
        if progress is not None:
            progress({"round": rnd, "coverage": prep.recon.coverage_fraction(),
                      "mean_h": prep.recon.mean_h_prime(), "elapsed_s": elapsed_s(t_start),
                      "n_views": prep.recon.n_views, "message": msg})

    # the compiled kernels load (or compile) in a thread of their own while the preparation,
    # mostly GIL-free numpy / scipy / embree, runs here (planner.search.kernel_warmup)
    warmup = KernelWarmup(params.limits)
    owned.callback(warmup.close)
    prep = prepare(scene, params)
    owned.callback(prep.search.close)
    warmup.close()
    report(0, f"prepared: {len(prep.candidates)} candidates, {prep.n_samples} surface points")
    launch = launch_points(scene, n_uavs, launch_enu)
    tracks: list[Track] = []
    for i in range(n_uavs):
        start = safe_start(prep, launch, i, ids)
        tracks.append(Track(vid=ids[i], launch=launch[i].copy(), start=start,
                            pos=start.copy()))
    keepouts = [Keepout.launch_column(t.launch, t.start) for t in tracks]
    search = prep.search
    d_max = prep.camera.d_max_m
    n_t = n_tasks_for(scene, params.rlm)
    task_z = float(np.median(prep.candidates[:, 2]))
    # a tall scene gets tasks with heights (planner.recon.tasks3d); None: the paper's horizontal
    # ones
    layers = tall_layers(scene, params, d_max, n_uavs, prep.candidates,
                         lattice_spacing_m(scene, params))
    steal = steal_rule(sp, layers is not None)  # None: no work stealing
    # no surface group left unseen (planner.mission.group_rule; None: recon.group_stop off)
    groups = group_rule(prep, params, lattice_spacing_m(scene, params))

    over = params.recon.overshoot_time_fraction
    reach_t_s: list[float] = []  # the longest mission time when the target was first reached

    def covered(groups_too: bool = True) -> bool:  # the stop test on coverage
        ok = stop_coverage(prep.recon, prep.samples, layers) >= params.recon.target_fraction \
            and (not groups_too or groups is None or groups.satisfied(prep.recon.h_prime))
        if not ok or over is None or not groups_too:
            return ok
        t_s = max(t.t_end for t in tracks)  # then flown on (ReconParams)
        if not reach_t_s:
            reach_t_s.append(t_s)
            log.info("coverage target reached at %.0f s: flown on to %.0f s", t_s,
                     (1.0 + over) * t_s)
        return t_s >= (1.0 + over) * reach_t_s[0]
    reached = f"coverage target {params.recon.target_fraction:.0%} reached" + (
        "" if groups is None else ", every surface group covered or reported") + (
        "" if over is None else f", then flown on {over:.0%} of the mission time")
    stop = ""
    rnd = 0
    idle = 0  # consecutive rounds without progress
    for rnd in range(1, sp.max_rounds + 1):
        cov0, views0 = stop_coverage(prep.recon, prep.samples, layers), prep.recon.n_views
        h0 = prep.recon.mean_h_prime()
        # the global target holds, a surface group does not: its tasks, its gain rule (not
        # ``not covered()``: while flown on past the target, overshoot_time_fraction, that is
        # False with every group covered, and a round of no group tasks would end the planning)
        group_round = groups if groups is not None and covered(False) \
            and not groups.satisfied(prep.recon.h_prime) else None
        tasks = round_task_points(scene, prep, params, layers, group_round, n_t, task_z, seed, rnd)
        if len(tasks) == 0:
            stop = "no task left on the loss map"
            break
        seqs, tasks = round_sequences(tracks, tasks, params, layers, group_round, seed, rnd)
        tasks_xy = tasks[:, :2]
        # interleaved: the vehicle whose plan ends earliest searches next; one that is more
        # than balance_slack_s ahead of the earliest other vehicle drops the rest of this
        # round's tasks
        # (the next round's RLM re-localises them), so the vehicles' mission times stay level
        queues = [list(q) for q in seqs]
        allocated = {j for j, q in enumerate(queues) if q}  # steal_rule's "unallocated" others
        searched = 0  # a round always makes at least one search (no stall on the rule)
        stuck: set[int] = set()  # vehicles whose last search failed: not the balance reference
        tried: dict[int, set[int]] = {}  # task -> vehicles whose search for it failed this round
        while any(queues) and not stop:
            if steal is not None:  # the earliest vehicle with no task left takes one
                steal_task(queues, [t.t_end for t in tracks], [t.pos for t in tracks], tasks,
                           stuck | {j for j, t in enumerate(tracks) if sp.mission_time_budget_s
                                    is not None and t.t_end >= sp.mission_time_budget_s}
                           | (allocated if steal[1] else set()), steal[0], tried)
            vi = min((j for j in range(n_uavs) if queues[j]), key=lambda j: tracks[j].t_end)
            tr, ti = tracks[vi], queues[vi].pop(0)
            if sp.max_expansions_total is not None and expansions >= sp.max_expansions_total:
                stop = f"planning work budget ({sp.max_expansions_total} expansions)"
                break
            if deadline is not None and time.monotonic() > deadline:
                stop = f"planning wall-time cap ({sp.max_wall_s:g} s)"
                break
            if sp.mission_time_budget_s is not None and tr.t_end >= sp.mission_time_budget_s:
                queues[vi] = []
                continue
            lead = tr.t_end - min((o.t_end for j, o in enumerate(tracks)
                                   if j != vi and j not in stuck), default=tr.t_end)
            if sp.balance_slack_s is not None and lead > sp.balance_slack_s and searched:
                queues[vi] = []
                continue
            others = [o.timeline(params.limits) for o in tracks if o is not tr]
            kos = [k for j, k in enumerate(keepouts) if j != vi]
            tz = None if layers is None or sp.task_mode == "uniform" else float(tasks[ti, 2])
            z_tol, d_end = layers.z_tolerance_m if layers else 0.0, None
            if group_round is not None:  # reached only near the task
                tz, z_tol, d_end = float(tasks[ti, 2]), group_round.z_tol_m, group_round.d_end_m
                group_round.searched(ti, prep.recon.h_prime)
            res = search.search(tr.state(), tasks_xy[ti], others, kos, d_end, deadline=deadline,
                                task_z_m=tz, task_z_tol_m=z_tol)
            expansions += res.expansions
            applied = apply_search(tr, res, prep, others, kos)
            if applied:
                searched += 1
                stuck.discard(vi)
            else:  # no path, or no prefix of it ends where the vehicle can hover safely:
                # another vehicle may serve the task (else the next round offers it to this
                # one again, planner.mission.balance.hand_over)
                tried.setdefault(ti, set()).add(vi)
                late = {j for j, t in enumerate(tracks) if sp.mission_time_budget_s is not None
                        and t.t_end >= sp.mission_time_budget_s}
                taker = hand_over(queues, ti, [t.pos for t in tracks], tasks,
                                  stuck | tried[ti] | late)
                if taker is not None:
                    log.debug("%s: task %d handed over to %s", tr.vid, ti, tracks[taker].vid)
                if not res.steps:  # no path at all: brake, hover, then try again
                    stuck.add(vi)
                    if not brake(tr, prep, others, kos):
                        log.warning("%s cannot brake safely after a failed search", tr.vid)
                    elif hold(tr, sp.stuck_wait_s, prep, others, kos):
                        log.debug("%s: no safe extension; hovers %.0f s", tr.vid,
                                  sp.stuck_wait_s)
            what = (res.reason if not res.reached else "reached" if applied
                    else "reached, but no safe hover at any prefix's end")
            report(rnd, f"round {rnd}: {tr.vid} task {ti} {what} ({applied}/{len(res.steps)} "
                   f"steps applied, {res.expansions} expansions)")
            # the paper's termination tests, after every search (not only per round)
            if covered():
                stop = reached
            elif sum(t.energy(params) for t in tracks) >= sp.energy_budget:
                stop = f"energy budget {sp.energy_budget:g} reached"
        prep.params = params
        cov = stop_coverage(prep.recon, prep.samples, layers)  # tall: the structure's too
        energy = sum(t.energy(params) for t in tracks)
        report(rnd, f"round {rnd} done: coverage {cov:.3f}, energy {energy:.1f}")
        if group_round is not None:
            group_round.end_round(prep.recon.h_prime)
        if stop:
            break
        if covered():
            stop = reached
        elif energy >= sp.energy_budget:
            stop = f"energy budget {sp.energy_budget:g} reached"
        elif prep.recon.n_views == views0 or (cov - cov0 < 1e-4
                                               and prep.recon.mean_h_prime() - h0 < 1e-3):
            idle += 1  # a round of failed searches (vehicles blocked, hovering) may be followed
            if idle >= sp.no_progress_rounds:  # by a good one: only consecutive ones stop
                stop = "no progress"
        elif (sp.mission_time_budget_s is not None
              and min(t.t_end for t in tracks) >= sp.mission_time_budget_s):
            stop = "mission time budget"
        else:
            idle = 0
        if stop:
            break
    else:
        stop = f"max_rounds ({sp.max_rounds})"
    log.info("planning stopped after round %d: %s", rnd, stop)
    if prep.recon.n_views == 0:
        raise PlanningError("no viewpoint could be planned: every search failed (no safe, "
                            "reachable candidates within the limits)")

    def note(msg: str) -> None:
        report(rnd, msg)

    return_legs(tracks, keepouts, prep, params, note)
    return assemble_plan(scene, params, prep, LoopOutcome(
        tracks, keepouts, launch, rnd, stop, expansions, t_start, groups, layers), note)


__all__ = ["Progress", "Step", "Track", "plan_mission"]
