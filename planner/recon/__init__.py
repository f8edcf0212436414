"""Reconstructability: camera model, candidate viewpoints, visibility, the heuristic (paper eq.
1-8) and the loss map with its task locations.

Modules: camera, candidates, capture_gain, heuristic, reconstructability, rlm, surface_groups,
tasks3d, visibility (delta's caches and queries; its batch pass visible_pairs over sample_grid and
occlusion; its reference twin visibility_reference).
"""

# The public face of planner.recon: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from planner.recon.camera import Camera, bool_fov, camera_basis, scalar_camera_basis
    from planner.recon.candidates import (
        candidate_viewpoints,
        in_geofence,
        lattice_points,
        lattice_spacing_m,
        search_radii,
    )
    from planner.recon.capture_gain import gain_rule_on, worth_capturing
    from planner.recon.compiled_commit import reference_store_commit, state_ready, store_commit
    from planner.recon.compiled_fov import fov_all32, fov_one
    from planner.recon.compiled_geometry import (
        reference_set_geometry,
        reference_unit_to_view,
        set_geometry,
        unit_to_view,
    )
    from planner.recon.compiled_pairs import pair_inputs, pair_products, slot_inputs, slot_sums
    from planner.recon.compiled_range import (
        range_pairs,
        ray_inputs,
        reference_range_pairs,
        reference_ray_inputs,
    )
    from planner.recon.fft_same import fft_convolve_same
    from planner.recon.gain_memo import GainMemo
    from planner.recon.greedy_views import GREEDY_MAX_VIEWS, GREEDY_SAMPLE, additive_gains
    from planner.recon.heuristic import (
        h_prime_of,
        point_contributions,
        reference_h,
        w_pair,
        w_terms,
    )
    from planner.recon.image_range import ImageRange, image_rays, reference_far_share
    from planner.recon.occlusion import Occlusion
    from planner.recon.pair_weights import (
        pair_delta_h,
        reference_pair_delta_h,
        reference_pair_weights,
        view_geometry,
    )
    from planner.recon.query_reference import reference_query
    from planner.recon.reconstructability import ReconState
    from planner.recon.rlm import (
        LossMap,
        loss_map,
        n_tasks_for,
        reference_loss_map,
        reference_select_tasks,
        select_tasks,
    )
    from planner.recon.sample_grid import NEAR_CELLS, SampleGrid
    from planner.recon.stored_obs import StoredObservations
    from planner.recon.strided_query import reference_strided_gain, strided_gain_query
    from planner.recon.surface_groups import (
        DOWN,
        NO_GROUP,
        UP,
        SurfaceGroups,
        face_buildings,
        orientation_names,
        orientation_of,
        reachable_share,
    )
    from planner.recon.tasks3d import TaskLayers, is_tall, layered_tasks, stop_coverage, tall_layers
    from planner.recon.view_record import ViewTerms
    from planner.recon.visibility import (
        SampleSet,
        Visibility,
        VisibleSet,
        counted_cos_min,
        counted_range_m,
    )
    from planner.recon.visibility_reference import reference_visible, segment_hits_triangles
    from planner.recon.visible_pairs import VisiblePairs

__all__ = [
    "DOWN",
    "GREEDY_MAX_VIEWS",
    "GREEDY_SAMPLE",
    "NEAR_CELLS",
    "NO_GROUP",
    "UP",
    "Camera",
    "GainMemo",
    "ImageRange",
    "LossMap",
    "Occlusion",
    "ReconState",
    "SampleGrid",
    "SampleSet",
    "StoredObservations",
    "SurfaceGroups",
    "TaskLayers",
    "ViewTerms",
    "Visibility",
    "VisiblePairs",
    "VisibleSet",
    "additive_gains",
    "bool_fov",
    "camera_basis",
    "candidate_viewpoints",
    "counted_cos_min",
    "counted_range_m",
    "face_buildings",
    "fft_convolve_same",
    "fov_all32",
    "fov_one",
    "gain_rule_on",
    "h_prime_of",
    "image_rays",
    "in_geofence",
    "is_tall",
    "lattice_points",
    "lattice_spacing_m",
    "layered_tasks",
    "loss_map",
    "n_tasks_for",
    "orientation_names",
    "orientation_of",
    "pair_delta_h",
    "pair_inputs",
    "pair_products",
    "point_contributions",
    "range_pairs",
    "ray_inputs",
    "reachable_share",
    "reference_far_share",
    "reference_h",
    "reference_loss_map",
    "reference_pair_delta_h",
    "reference_pair_weights",
    "reference_query",
    "reference_range_pairs",
    "reference_ray_inputs",
    "reference_select_tasks",
    "reference_set_geometry",
    "reference_store_commit",
    "reference_strided_gain",
    "reference_unit_to_view",
    "reference_visible",
    "scalar_camera_basis",
    "search_radii",
    "segment_hits_triangles",
    "select_tasks",
    "set_geometry",
    "slot_inputs",
    "slot_sums",
    "state_ready",
    "stop_coverage",
    "store_commit",
    "strided_gain_query",
    "tall_layers",
    "unit_to_view",
    "view_geometry",
    "w_pair",
    "w_terms",
    "worth_capturing",
]

_LAZY = {
    "DOWN": "planner.recon.surface_groups",
    "GREEDY_MAX_VIEWS": "planner.recon.greedy_views",
    "GREEDY_SAMPLE": "planner.recon.greedy_views",
    "NEAR_CELLS": "planner.recon.sample_grid",
    "NO_GROUP": "planner.recon.surface_groups",
    "UP": "planner.recon.surface_groups",
    "Camera": "planner.recon.camera",
    "GainMemo": "planner.recon.gain_memo",
    "ImageRange": "planner.recon.image_range",
    "LossMap": "planner.recon.rlm",
    "Occlusion": "planner.recon.occlusion",
    "ReconState": "planner.recon.reconstructability",
    "SampleGrid": "planner.recon.sample_grid",
    "SampleSet": "planner.recon.visibility",
    "StoredObservations": "planner.recon.stored_obs",
    "SurfaceGroups": "planner.recon.surface_groups",
    "TaskLayers": "planner.recon.tasks3d",
    "ViewTerms": "planner.recon.view_record",
    "Visibility": "planner.recon.visibility",
    "VisiblePairs": "planner.recon.visible_pairs",
    "VisibleSet": "planner.recon.visibility",
    "additive_gains": "planner.recon.greedy_views",
    "bool_fov": "planner.recon.camera",
    "camera_basis": "planner.recon.camera",
    "candidate_viewpoints": "planner.recon.candidates",
    "counted_cos_min": "planner.recon.visibility",
    "counted_range_m": "planner.recon.visibility",
    "face_buildings": "planner.recon.surface_groups",
    "fft_convolve_same": "planner.recon.fft_same",
    "fov_all32": "planner.recon.compiled_fov",
    "fov_one": "planner.recon.compiled_fov",
    "gain_rule_on": "planner.recon.capture_gain",
    "h_prime_of": "planner.recon.heuristic",
    "image_rays": "planner.recon.image_range",
    "in_geofence": "planner.recon.candidates",
    "is_tall": "planner.recon.tasks3d",
    "lattice_points": "planner.recon.candidates",
    "lattice_spacing_m": "planner.recon.candidates",
    "layered_tasks": "planner.recon.tasks3d",
    "loss_map": "planner.recon.rlm",
    "n_tasks_for": "planner.recon.rlm",
    "orientation_names": "planner.recon.surface_groups",
    "orientation_of": "planner.recon.surface_groups",
    "pair_delta_h": "planner.recon.pair_weights",
    "pair_inputs": "planner.recon.compiled_pairs",
    "pair_products": "planner.recon.compiled_pairs",
    "point_contributions": "planner.recon.heuristic",
    "range_pairs": "planner.recon.compiled_range",
    "ray_inputs": "planner.recon.compiled_range",
    "reachable_share": "planner.recon.surface_groups",
    "reference_far_share": "planner.recon.image_range",
    "reference_h": "planner.recon.heuristic",
    "reference_loss_map": "planner.recon.rlm",
    "reference_pair_delta_h": "planner.recon.pair_weights",
    "reference_pair_weights": "planner.recon.pair_weights",
    "reference_query": "planner.recon.query_reference",
    "reference_range_pairs": "planner.recon.compiled_range",
    "reference_ray_inputs": "planner.recon.compiled_range",
    "reference_select_tasks": "planner.recon.rlm",
    "reference_set_geometry": "planner.recon.compiled_geometry",
    "reference_store_commit": "planner.recon.compiled_commit",
    "reference_strided_gain": "planner.recon.strided_query",
    "reference_unit_to_view": "planner.recon.compiled_geometry",
    "reference_visible": "planner.recon.visibility_reference",
    "scalar_camera_basis": "planner.recon.camera",
    "search_radii": "planner.recon.candidates",
    "segment_hits_triangles": "planner.recon.visibility_reference",
    "select_tasks": "planner.recon.rlm",
    "set_geometry": "planner.recon.compiled_geometry",
    "slot_inputs": "planner.recon.compiled_pairs",
    "slot_sums": "planner.recon.compiled_pairs",
    "state_ready": "planner.recon.compiled_commit",
    "stop_coverage": "planner.recon.tasks3d",
    "store_commit": "planner.recon.compiled_commit",
    "strided_gain_query": "planner.recon.strided_query",
    "tall_layers": "planner.recon.tasks3d",
    "unit_to_view": "planner.recon.compiled_geometry",
    "view_geometry": "planner.recon.pair_weights",
    "w_pair": "planner.recon.heuristic",
    "w_terms": "planner.recon.heuristic",
    "worth_capturing": "planner.recon.capture_gain",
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
