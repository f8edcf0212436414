"""The planner's outer loop: preparation, tracks and legs, separation, the flyable check and the
completion record.

Modules: balance, completion, flyable, group_pass, group_rule, legs, outer_loop, plan_assembly,
prep, replan, round_tasks, separation, sorties, track.
"""

# The public face of planner.mission: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.mission.balance import hand_over, steal_rule, steal_task
    from planner.mission.completion import Completion, completion_from_dict
    from planner.mission.cut_pieces import SAME_TIME_S, Cutter, shift_poly
    from planner.mission.equal_coverage import photos_at_coverage
    from planner.mission.flight_cuts import CutReport, cut_flights
    from planner.mission.flyable import FlyCheck, PlanNotFlyable, check_flyable, planned_safety
    from planner.mission.gc_hold import FrozenBefore
    from planner.mission.group_floor import GroupFloor, group_labels
    from planner.mission.group_pass import pass_exit, pass_exits
    from planner.mission.group_rule import (
        REQUIRED,
        SMALL,
        STALLED,
        UNREACHABLE,
        GroupRule,
        assign_earliest,
        build_rule,
    )
    from planner.mission.lazy_greedy import plain_greedy
    from planner.mission.legs import apply_search, brake, hold, return_home
    from planner.mission.outer_loop import Progress, plan_mission
    from planner.mission.plan_assembly import (
        LoopOutcome,
        Note,
        assemble_plan,
        elapsed_s,
        return_legs,
    )
    from planner.mission.prep import Prepared, build_recon, prepare, safe_space, safe_start
    from planner.mission.prune_captures import PruneReport, guard_half, keep_level_h, recon_of
    from planner.mission.prune_samples import (
        PruneSamples,
        fresh_prune_samples,
        fresh_seed,
        own_count_samples,
        prune_count_deg,
        pruning_visibility,
    )
    from planner.mission.reaim_captures import (
        ReaimReport,
        candidate_times,
        capped_h_sum,
        interval_ok,
        pitch_grid_rad,
    )
    from planner.mission.reaim_gains import GroupGains, fov_masks, group_bases
    from planner.mission.replan import warm_imports
    from planner.mission.replan_base import (
        Chain,
        ReplanBase,
        View,
        ViewKey,
        canonical_order,
        chain_index,
        chain_views,
        full_coverage,
        reference_start_state,
        view_key,
    )
    from planner.mission.replan_legs import drop_keepout, last_photo_before_s, splice
    from planner.mission.replan_result import CONTINUITY_TOL, ReplanError, ReplanResult, validate
    from planner.mission.replan_rounds import return_order, search_rounds
    from planner.mission.round_tasks import round_sequences, round_task_points, uniform_tasks
    from planner.mission.separation import (
        AfterEnd,
        ClearanceFn,
        MinResult,
        min_clearance,
        min_separation,
        min_separation_fleet,
        piece_coeffs,
        reference_min_clearance,
        reference_min_separation,
    )
    from planner.mission.sortie_legs import SortieContext, ground_wh, shift_coeffs, slice_segments
    from planner.mission.sortie_replan import SortieReplan, replan_sorties
    from planner.mission.sortie_tasks import SortieTask, make_tasks
    from planner.mission.sorties import (
        prepared_context,
        sortie_energy_check,
        split_plan,
        split_prepared,
    )
    from planner.mission.stereo_partners import (
        median_depth_m,
        restrict_to_stereo,
        stereo_compatible,
    )
    from planner.mission.swap_captures import SwapReport
    from planner.mission.track import Track, turn_coeffs

__all__ = [
    "CONTINUITY_TOL",
    "REQUIRED",
    "SAME_TIME_S",
    "SMALL",
    "STALLED",
    "UNREACHABLE",
    "AfterEnd",
    "Chain",
    "ClearanceFn",
    "Completion",
    "CutReport",
    "Cutter",
    "FlyCheck",
    "FrozenBefore",
    "GroupFloor",
    "GroupGains",
    "GroupRule",
    "LoopOutcome",
    "MinResult",
    "Note",
    "PlanNotFlyable",
    "Prepared",
    "Progress",
    "PruneReport",
    "PruneSamples",
    "ReaimReport",
    "ReplanBase",
    "ReplanError",
    "ReplanResult",
    "SortieContext",
    "SortieReplan",
    "SortieTask",
    "SwapReport",
    "Track",
    "View",
    "ViewKey",
    "apply_search",
    "assemble_plan",
    "assign_earliest",
    "brake",
    "build_recon",
    "build_rule",
    "candidate_times",
    "canonical_order",
    "capped_h_sum",
    "chain_index",
    "chain_views",
    "check_flyable",
    "completion_from_dict",
    "cut_flights",
    "drop_keepout",
    "elapsed_s",
    "fov_masks",
    "fresh_prune_samples",
    "fresh_seed",
    "full_coverage",
    "ground_wh",
    "group_bases",
    "group_labels",
    "guard_half",
    "hand_over",
    "hold",
    "interval_ok",
    "keep_level_h",
    "last_photo_before_s",
    "make_tasks",
    "median_depth_m",
    "min_clearance",
    "min_separation",
    "min_separation_fleet",
    "own_count_samples",
    "pass_exit",
    "pass_exits",
    "photos_at_coverage",
    "piece_coeffs",
    "pitch_grid_rad",
    "plain_greedy",
    "plan_mission",
    "planned_safety",
    "prepare",
    "prepared_context",
    "prune_count_deg",
    "pruning_visibility",
    "recon_of",
    "reference_min_clearance",
    "reference_min_separation",
    "reference_start_state",
    "replan_sorties",
    "restrict_to_stereo",
    "return_home",
    "return_legs",
    "return_order",
    "round_sequences",
    "round_task_points",
    "safe_space",
    "safe_start",
    "search_rounds",
    "shift_coeffs",
    "shift_poly",
    "slice_segments",
    "sortie_energy_check",
    "splice",
    "split_plan",
    "split_prepared",
    "steal_rule",
    "steal_task",
    "stereo_compatible",
    "turn_coeffs",
    "uniform_tasks",
    "validate",
    "view_key",
    "warm_imports",
]

_LAZY = {
    "CONTINUITY_TOL": "planner.mission.replan_result",
    "REQUIRED": "planner.mission.group_rule",
    "SAME_TIME_S": "planner.mission.cut_pieces",
    "SMALL": "planner.mission.group_rule",
    "STALLED": "planner.mission.group_rule",
    "UNREACHABLE": "planner.mission.group_rule",
    "AfterEnd": "planner.mission.separation",
    "Chain": "planner.mission.replan_base",
    "ClearanceFn": "planner.mission.separation",
    "Completion": "planner.mission.completion",
    "CutReport": "planner.mission.flight_cuts",
    "Cutter": "planner.mission.cut_pieces",
    "FlyCheck": "planner.mission.flyable",
    "FrozenBefore": "planner.mission.gc_hold",
    "GroupFloor": "planner.mission.group_floor",
    "GroupGains": "planner.mission.reaim_gains",
    "GroupRule": "planner.mission.group_rule",
    "LoopOutcome": "planner.mission.plan_assembly",
    "MinResult": "planner.mission.separation",
    "Note": "planner.mission.plan_assembly",
    "PlanNotFlyable": "planner.mission.flyable",
    "Prepared": "planner.mission.prep",
    "Progress": "planner.mission.outer_loop",
    "PruneReport": "planner.mission.prune_captures",
    "PruneSamples": "planner.mission.prune_samples",
    "ReaimReport": "planner.mission.reaim_captures",
    "ReplanBase": "planner.mission.replan_base",
    "ReplanError": "planner.mission.replan_result",
    "ReplanResult": "planner.mission.replan_result",
    "SortieContext": "planner.mission.sortie_legs",
    "SortieReplan": "planner.mission.sortie_replan",
    "SortieTask": "planner.mission.sortie_tasks",
    "SwapReport": "planner.mission.swap_captures",
    "Track": "planner.mission.track",
    "View": "planner.mission.replan_base",
    "ViewKey": "planner.mission.replan_base",
    "apply_search": "planner.mission.legs",
    "assemble_plan": "planner.mission.plan_assembly",
    "assign_earliest": "planner.mission.group_rule",
    "brake": "planner.mission.legs",
    "build_recon": "planner.mission.prep",
    "build_rule": "planner.mission.group_rule",
    "candidate_times": "planner.mission.reaim_captures",
    "canonical_order": "planner.mission.replan_base",
    "capped_h_sum": "planner.mission.reaim_captures",
    "chain_index": "planner.mission.replan_base",
    "chain_views": "planner.mission.replan_base",
    "check_flyable": "planner.mission.flyable",
    "completion_from_dict": "planner.mission.completion",
    "cut_flights": "planner.mission.flight_cuts",
    "drop_keepout": "planner.mission.replan_legs",
    "elapsed_s": "planner.mission.plan_assembly",
    "fov_masks": "planner.mission.reaim_gains",
    "fresh_prune_samples": "planner.mission.prune_samples",
    "fresh_seed": "planner.mission.prune_samples",
    "full_coverage": "planner.mission.replan_base",
    "ground_wh": "planner.mission.sortie_legs",
    "group_bases": "planner.mission.reaim_gains",
    "group_labels": "planner.mission.group_floor",
    "guard_half": "planner.mission.prune_captures",
    "hand_over": "planner.mission.balance",
    "hold": "planner.mission.legs",
    "interval_ok": "planner.mission.reaim_captures",
    "keep_level_h": "planner.mission.prune_captures",
    "last_photo_before_s": "planner.mission.replan_legs",
    "make_tasks": "planner.mission.sortie_tasks",
    "median_depth_m": "planner.mission.stereo_partners",
    "min_clearance": "planner.mission.separation",
    "min_separation": "planner.mission.separation",
    "min_separation_fleet": "planner.mission.separation",
    "own_count_samples": "planner.mission.prune_samples",
    "pass_exit": "planner.mission.group_pass",
    "pass_exits": "planner.mission.group_pass",
    "photos_at_coverage": "planner.mission.equal_coverage",
    "piece_coeffs": "planner.mission.separation",
    "pitch_grid_rad": "planner.mission.reaim_captures",
    "plain_greedy": "planner.mission.lazy_greedy",
    "plan_mission": "planner.mission.outer_loop",
    "planned_safety": "planner.mission.flyable",
    "prepare": "planner.mission.prep",
    "prepared_context": "planner.mission.sorties",
    "prune_count_deg": "planner.mission.prune_samples",
    "pruning_visibility": "planner.mission.prune_samples",
    "recon_of": "planner.mission.prune_captures",
    "reference_min_clearance": "planner.mission.separation",
    "reference_min_separation": "planner.mission.separation",
    "reference_start_state": "planner.mission.replan_base",
    "replan_sorties": "planner.mission.sortie_replan",
    "restrict_to_stereo": "planner.mission.stereo_partners",
    "return_home": "planner.mission.legs",
    "return_legs": "planner.mission.plan_assembly",
    "return_order": "planner.mission.replan_rounds",
    "round_sequences": "planner.mission.round_tasks",
    "round_task_points": "planner.mission.round_tasks",
    "safe_space": "planner.mission.prep",
    "safe_start": "planner.mission.prep",
    "search_rounds": "planner.mission.replan_rounds",
    "shift_coeffs": "planner.mission.sortie_legs",
    "shift_poly": "planner.mission.cut_pieces",
    "slice_segments": "planner.mission.sortie_legs",
    "sortie_energy_check": "planner.mission.sorties",
    "splice": "planner.mission.replan_legs",
    "split_plan": "planner.mission.sorties",
    "split_prepared": "planner.mission.sorties",
    "steal_rule": "planner.mission.balance",
    "steal_task": "planner.mission.balance",
    "stereo_compatible": "planner.mission.stereo_partners",
    "turn_coeffs": "planner.mission.track",
    "uniform_tasks": "planner.mission.round_tasks",
    "validate": "planner.mission.replan_result",
    "view_key": "planner.mission.replan_base",
    "warm_imports": "planner.mission.replan",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
