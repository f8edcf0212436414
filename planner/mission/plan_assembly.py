"""The end of planner.mission.outer_loop: every vehicle's return leg, the photos chosen again
(re-aimed, pruned), the Plan, its validation, metrics and completion record, and the split into
sorties for a battery.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

from planner.arrays import FloatArray, IntArray
from planner.errors import PlanningError
from planner.io.planfile import Capture, Completion, Plan, VehiclePlan, plan_params_dict
from planner.mission.legs import return_home
from planner.mission.track import Track
from planner.params import PlannerParams, SearchParams
from planner.scene.scene import Scene
from planner.search.kernels import Keepout
from planner.traj.trajectory import reference_jerk_energy
from planner.yardstick.evaluate import scene_reload_args

if TYPE_CHECKING:
    from planner.mission.group_rule import GroupRule
    from planner.mission.prep import Prepared
    from planner.mission.prune_captures import PruneReport
    from planner.mission.prune_samples import PruneSamples
    from planner.recon.tasks3d import TaskLayers

log = logging.getLogger(__name__)

#: a progress note of the planning run (the round is the caller's)
Note = Callable[[str], None]


def elapsed_s(t0_monotonic_s: float) -> float:
    """Seconds since ``t0_monotonic_s`` (``time.monotonic``), to the millisecond."""
    return round(time.monotonic() - t0_monotonic_s, 3)


@dataclass(frozen=True)
class LoopOutcome:
    """What the rounds of the outer loop leave for the plan's assembly.

    launch_enu: (n, 3) metres ENU, the vehicles' launch points. ``groups``: the surface group
    rule (None: ``recon.group_stop`` off); ``layers``: a tall scene's height layers (None: the
    paper's horizontal tasks)."""

    tracks: list[Track]
    keepouts: list[Keepout]
    launch_enu: FloatArray
    rounds: int
    stop_reason: str
    expansions: int
    t_start_monotonic_s: float
    groups: GroupRule | None
    layers: TaskLayers | None


def return_legs(tracks: list[Track], keepouts: list[Keepout], prep: Prepared,
                params: PlannerParams, note: Note) -> None:
    """Every vehicle's return leg, in vehicle order; one that is blocked (typically by another
    vehicle hovering at the end of its plan, which waiting cannot clear) is retried after the
    others returned. Raises the PlanningError of the last blocked one when a pass returns none.
    """
    pending = list(range(len(tracks)))
    while pending:
        failed: list[int] = []
        error: PlanningError | None = None
        for vi in pending:
            tr = tracks[vi]
            try:
                return_home(tr, [o.timeline(params.limits) for o in tracks if o is not tr],
                            [k for j, k in enumerate(keepouts) if j != vi], prep)
            except PlanningError as e:
                log.info("%s: return blocked, retried after the others (%s)", tr.vid, e)
                failed.append(vi)
                error = e
                continue
            note(f"{tr.vid}: return leg planned, mission {tr.t_end:.0f} s")
        if len(failed) == len(pending):
            assert error is not None
            raise error
        pending = failed


def assemble_plan(scene: Scene, params: PlannerParams, prep: Prepared, out: LoopOutcome,
                  note: Note) -> Plan:
    """The validated Plan of the returned tracks ``out.tracks`` (planner.mission.outer_loop's
    steps 3-5 after the return legs): photos re-aimed / pruned as ``params.search`` says, the
    flights cut between the photos kept (``search.cut_flights``), validation (PlanningError
    when the plan breaks d_safe, d_clear or a limit), metrics, the completion record, sorties
    for a battery."""
    from planner.recon.tasks3d import stop_coverage
    from planner.yardstick.evaluate import measure_plan, plan_metrics

    sp, tracks, search = params.search, out.tracks, prep.search
    photos = [[Capture(t, p, y, g) for t, p, y, g in tr.captures] for tr in tracks]
    reaimed = None
    reaim_kept = "reaimed"
    trajs = [tr.trajectory() for tr in tracks]
    pruned = pruned_split = swapped = None
    photos_out = photos
    labels = None  # the surface groups held by search.prune_group_floor
    if sp.prune_group_floor is not None and (sp.prune_captures or sp.reaim_captures):
        from planner.mission.group_floor import group_labels

        labels = group_labels(scene, prep.samples, params.recon)
    on = _prune_samples(scene, prep, params, labels, note)
    if not sp.reaim_captures or sp.reaim_keep_smaller:
        photos_out, pruned, pruned_split, swapped = _pruned(photos, on, params, note)
    if sp.reaim_captures:  # the photos chosen again along the flown paths (time x pitch)
        from planner.mission.reaim_captures import reaim_captures

        again, reaimed = reaim_captures(trajs, photos, prep.samples, prep.camera,
                                        prep.visibility, params.recon, sp, labels)
        note(f"capture re-aiming: {reaimed.n_before} -> {reaimed.n_after} photos")
        out_r = _pruned(again, on, params, note)
        n_r, n_p = sum(map(len, out_r[0])), sum(map(len, photos_out))
        if sp.reaim_keep_smaller and n_r > n_p:  # after the pruning the search's are fewer
            reaim_kept = "planned"
            note(f"capture re-aiming: {n_r} photos after the pruning against the planned "
                 f"photos' {n_p}: the planned photos kept")
        else:
            photos_out, pruned, pruned_split, swapped = out_r
    photos = photos_out
    if sp.prune_captures:
        from planner.mission.prune_captures import recon_of

        prep.recon = recon_of(photos, prep)  # the kept photos: coverage, progress, metrics
    cut = None
    if sp.cut_flights:  # the flights shortened between the photos kept
        from planner.mission.flight_cuts import cut_flights

        trajs, photos, cut = cut_flights(trajs, photos, out.keepouts, params, search.safety)
        note(f"flight cuts: {sum(cut.cuts)} cuts, {sum(cut.saved_s):.0f} s of flight saved")
    vehicles = [VehiclePlan(tr.vid, tr.launch.copy(), traj, caps)
                for tr, traj, caps in zip(tracks, trajs, photos, strict=True)]
    plan = Plan(origin=scene.origin, scene_path=scene.source, scene_sha256=scene.sha256,
                params=plan_params_dict(
                    params, n_uavs=len(tracks), launch_enu=out.launch_enu.tolist(),
                    d_ext_m=search.d_ext, r_neib_m=search.r_neib, c_ref=prep.c_ref,
                    j_ref=reference_jerk_energy(params.limits), **scene_reload_args(scene)),
                vehicles=vehicles, metrics={}, scene_name=scene.name)
    measured = measure_plan(plan, params, prep.space.clearance_m, prep.space.error_bound_m)
    problems = measured[1]  # check_plan's reasons, with plan_metrics' figures (computed once)
    if problems:
        raise PlanningError("the planned mission is invalid: " + "; ".join(problems))
    plan.metrics.update(plan_metrics(plan, params, prep.space.clearance_m,
                                     prep.space.error_bound_m, recon=prep.recon,
                                     measured=measured))
    if reaimed is not None:
        plan.metrics["capture_reaiming"] = {**reaimed.to_dict(), "kept": reaim_kept}
    if pruned is not None:
        plan.metrics["capture_pruning"] = pruned.to_dict()
    if pruned_split is not None:
        plan.metrics["capture_pruning_split"] = pruned_split.to_dict()
    if swapped is not None:
        plan.metrics["capture_exchanges"] = swapped
    if cut is not None:
        plan.metrics["flight_cuts"] = cut.to_dict()
    plan.metrics["planning_time_s"] = elapsed_s(out.t_start_monotonic_s)
    plan.metrics["stop_reason"] = out.stop_reason
    if out.groups is not None:
        plan.metrics["surface_groups"] = out.groups.report(prep.recon.h_prime)
    plan.metrics["rounds"] = out.rounds
    plan.metrics["expansions"] = out.expansions
    if out.layers is not None:
        plan.metrics["stop_coverage"] = stop_coverage(prep.recon, prep.samples, out.layers)
    # the share the plan is meant to hold: the split pass's own target when it has one (the
    # mission then flies to target_fraction and its photos are pruned back down to it), read
    # on the samples that pass held it on (the pruning's own, planner.mission.prune_samples,
    # when it has them, or the planner's counted within the pruning's own incidence limit)
    target = _split_target(params) if pruned_split is not None else params.recon.target_fraction
    held = (pruned_split.coverage_after if pruned_split is not None
            and on.visibility is not prep.visibility else plan.metrics["coverage"])
    plan.completion = Completion.of(float(held), target, out.stop_reason)
    if plan.completion.complete:
        note(f"plan complete: {out.stop_reason}")
    else:
        log.warning("plan %s", plan.completion.describe())
        note(f"plan incomplete: {plan.completion.describe()}")
    if params.battery.capacity_wh is not None:  # missions longer than a battery
        from planner.mission.sorties import split_prepared

        plan = split_prepared(plan, params, prep)
        note(f"{plan.metrics['sorties']['n']} sortie(s) for a "
             f"{params.battery.capacity_wh:g} Wh battery")
    return plan


def _prune_samples(scene: Scene, prep: Prepared, params: PlannerParams,
                   labels: IntArray | None, note: Note) -> PruneSamples:
    """What the pruning passes read h' on: the planner's samples (with ``labels``), or with
    ``search.prune_fresh_density_per_m2`` a set of their own (planner.mission.prune_samples)."""
    from planner.mission.prune_samples import (
        PruneSamples,
        fresh_prune_samples,
        own_count_samples,
    )

    planners = PruneSamples(prep.samples, prep.camera, prep.visibility, labels)
    if not params.search.prune_captures:
        return planners
    if params.search.prune_fresh_density_per_m2 is None:
        return own_count_samples(scene, params, planners)  # prune_count_max_incidence_deg
    on = fresh_prune_samples(scene, params, prep.camera)
    note(f"capture pruning on {on.n_samples} samples of its own "
         f"({params.search.prune_fresh_density_per_m2:g} per m^2)")
    return on


def _pruned(photos: list[list[Capture]], on: PruneSamples, params: PlannerParams, note: Note
            ) -> tuple[list[list[Capture]], PruneReport | None, PruneReport | None,
                       dict[str, object] | None]:
    """The photos after the pruning passes ``params.search`` asks for (planner.mission.
    prune_captures: the floor pass, then the split pass; then the exchanges,
    planner.mission.swap_captures), with their reports (None: not run), h' read on ``on``'s
    samples. ``on.labels``: the samples' surface groups for ``search.prune_group_floor``
    (planner.mission.group_floor), held by both pruning passes (not by the exchanges)."""
    sp = params.search
    if not sp.prune_captures:
        return photos, None, None, None
    from planner.mission.prune_captures import prune_captures

    labels = on.labels
    photos, pruned = prune_captures(photos, on.camera, on.visibility, params.recon, sp,
                                    labels=labels)
    note(f"capture pruning: {pruned.n_before} -> {pruned.n_after} photos")
    if not sp.prune_split_pass:
        return photos, pruned, None, None
    # then down to the target on a half it did not choose on
    pool = photos
    photos, pruned_split = prune_captures(pool, on.camera, on.visibility, params.recon,
                                          _split_params(sp), sp.prune_split_target, labels)
    note(f"capture pruning, split pass: {pruned_split.n_before} -> {pruned_split.n_after} "
         "photos")
    if not sp.prune_swap_pass:
        return photos, pruned, pruned_split, None
    photos, swapped = _swapped(pool, photos, on, params, note)
    return photos, pruned, pruned_split, swapped


def _split_params(sp: SearchParams) -> SearchParams:
    """The search parameters of the split pass (the pruning's "coverage_split" objective)."""
    return sp.model_copy(update={"prune_objective": sp.prune_split_objective})


def _split_target(params: PlannerParams) -> float:
    """The share of the guard half the split pass keeps: ``prune_split_target``, else
    ``recon.target_fraction``."""
    sp = params.search
    return params.recon.target_fraction if sp.prune_split_target is None \
        else sp.prune_split_target


def _swapped(pool: list[list[Capture]], photos: list[list[Capture]], on: PruneSamples,
             params: PlannerParams, note: Note
             ) -> tuple[list[list[Capture]], dict[str, object]]:
    """The split pass's photos ``photos`` (of ``pool``, its input) after the exchanges
    (planner.mission.swap_captures): the split pass run to ``swap_margin`` above its target,
    the exchanges, the split pass again to its target; kept only when that ends with fewer
    photos than ``photos`` (both hold the target on the guard half). The report: the exchange
    pass's (planner.mission.swap_captures.SwapReport), the photos after the second split
    pass and whether they were kept."""
    from planner.mission.prune_captures import prune_captures
    from planner.mission.swap_captures import swap_captures

    sp = params.search
    target, split = _split_target(params), _split_params(sp)
    mid_target = min(target + sp.swap_margin, 1.0)
    mid, _ = prune_captures(pool, on.camera, on.visibility, params.recon, split, mid_target)
    mid, rep = swap_captures(mid, pool, on.camera, on.visibility, params.recon, sp, target)
    out, _ = prune_captures(mid, on.camera, on.visibility, params.recon, split, target)
    n_out, n_in = sum(map(len, out)), sum(map(len, photos))
    note(f"capture exchanges: {rep.exchanges} at {mid_target:.3f}, "
         f"{n_out} photos against the split pass's {n_in}")
    kept = n_out < n_in
    return (out if kept else photos), {**rep.to_dict(), "n_final": n_out, "kept": kept}


__all__ = ["LoopOutcome", "Note", "assemble_plan", "elapsed_s", "return_legs"]
