"""Close the loop: render a plan's (or a flown mission's) photos, reconstruct them with COLMAP
(pycolmap) and a CPU dense stage (OpenCV SGM), and score the model against the true mesh as the
paper does (Error 90 / 95, Completeness at GSD-scaled thresholds), per building and overall.

Modules: ``views`` (poses, intrinsics), ``texture`` + ``render`` (photos), ``sparse`` (COLMAP),
``adjust`` (bundle adjustment held to the geotags), ``dense`` (OpenCV stereo + fusion),
``score`` (metrics), ``figures`` (pictures), ``pipeline`` (the stages in order, with wall
time and memory), ``source`` (plan file or mission directory).
"""

# The public face of daemon.reconstruct: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.reconstruct.adjust import adjust_to_geotags
    from daemon.reconstruct.consistency import PairCloud, depth_map, keep_mask, vote_counts
    from daemon.reconstruct.dense import (
        DenseResult,
        fuse_voxels,
        fuse_voxels_with_pairs,
        run_dense,
        select_precise,
        stereo_pairs,
    )
    from daemon.reconstruct.errors import ReconstructError
    from daemon.reconstruct.figures import completeness_figure, error_figure
    from daemon.reconstruct.pair_quality import (
        best_pairs_mask,
        best_precision_mask,
        depth_error_per_px_m,
        incidence_deg_image,
        triangulation_angle_deg,
    )
    from daemon.reconstruct.params import (
        DenseParams,
        ReconstructParams,
        RenderParams,
        ScoreParams,
        SparseParams,
    )
    from daemon.reconstruct.pipeline import Outcome, StageLog, reconstruct, render_views, write_ply
    from daemon.reconstruct.render import Rendered, Renderer, pixel_rays
    from daemon.reconstruct.score import (
        GROUND,
        Evaluation,
        Scores,
        SurfaceDistance,
        TruthSamples,
        building_ids,
        evaluate,
        thresholds_m,
        truth_samples,
    )
    from daemon.reconstruct.source import load_source
    from daemon.reconstruct.sparse import SparseResult, overlap_matrix, run_sparse, select_pairs
    from daemon.reconstruct.stereo_match import PairRect, match_pair, rectify_pair
    from daemon.reconstruct.subset import views_seeing
    from daemon.reconstruct.texture import NoiseTexture
    from daemon.reconstruct.views import (
        Intrinsics,
        View,
        intrinsics_for,
        views_from_manifest,
        views_from_plan,
    )

__all__ = [
    "GROUND",
    "DenseParams",
    "DenseResult",
    "Evaluation",
    "Intrinsics",
    "NoiseTexture",
    "Outcome",
    "PairCloud",
    "PairRect",
    "ReconstructError",
    "ReconstructParams",
    "RenderParams",
    "Rendered",
    "Renderer",
    "ScoreParams",
    "Scores",
    "SparseParams",
    "SparseResult",
    "StageLog",
    "SurfaceDistance",
    "TruthSamples",
    "View",
    "adjust_to_geotags",
    "best_pairs_mask",
    "best_precision_mask",
    "building_ids",
    "completeness_figure",
    "depth_error_per_px_m",
    "depth_map",
    "error_figure",
    "evaluate",
    "fuse_voxels",
    "fuse_voxels_with_pairs",
    "incidence_deg_image",
    "intrinsics_for",
    "keep_mask",
    "load_source",
    "match_pair",
    "overlap_matrix",
    "pixel_rays",
    "reconstruct",
    "rectify_pair",
    "render_views",
    "run_dense",
    "run_sparse",
    "select_pairs",
    "select_precise",
    "stereo_pairs",
    "thresholds_m",
    "triangulation_angle_deg",
    "truth_samples",
    "views_from_manifest",
    "views_from_plan",
    "views_seeing",
    "vote_counts",
    "write_ply",
]

_LAZY = {
    "GROUND": "daemon.reconstruct.score",
    "DenseParams": "daemon.reconstruct.params",
    "DenseResult": "daemon.reconstruct.dense",
    "Evaluation": "daemon.reconstruct.score",
    "Intrinsics": "daemon.reconstruct.views",
    "NoiseTexture": "daemon.reconstruct.texture",
    "Outcome": "daemon.reconstruct.pipeline",
    "PairCloud": "daemon.reconstruct.consistency",
    "PairRect": "daemon.reconstruct.stereo_match",
    "ReconstructError": "daemon.reconstruct.errors",
    "ReconstructParams": "daemon.reconstruct.params",
    "RenderParams": "daemon.reconstruct.params",
    "Rendered": "daemon.reconstruct.render",
    "Renderer": "daemon.reconstruct.render",
    "ScoreParams": "daemon.reconstruct.params",
    "Scores": "daemon.reconstruct.score",
    "SparseParams": "daemon.reconstruct.params",
    "SparseResult": "daemon.reconstruct.sparse",
    "StageLog": "daemon.reconstruct.pipeline",
    "SurfaceDistance": "daemon.reconstruct.score",
    "TruthSamples": "daemon.reconstruct.score",
    "View": "daemon.reconstruct.views",
    "adjust_to_geotags": "daemon.reconstruct.adjust",
    "best_pairs_mask": "daemon.reconstruct.pair_quality",
    "best_precision_mask": "daemon.reconstruct.pair_quality",
    "building_ids": "daemon.reconstruct.score",
    "completeness_figure": "daemon.reconstruct.figures",
    "depth_error_per_px_m": "daemon.reconstruct.pair_quality",
    "depth_map": "daemon.reconstruct.consistency",
    "error_figure": "daemon.reconstruct.figures",
    "evaluate": "daemon.reconstruct.score",
    "fuse_voxels": "daemon.reconstruct.dense",
    "fuse_voxels_with_pairs": "daemon.reconstruct.dense",
    "incidence_deg_image": "daemon.reconstruct.pair_quality",
    "intrinsics_for": "daemon.reconstruct.views",
    "keep_mask": "daemon.reconstruct.consistency",
    "load_source": "daemon.reconstruct.source",
    "match_pair": "daemon.reconstruct.stereo_match",
    "overlap_matrix": "daemon.reconstruct.sparse",
    "pixel_rays": "daemon.reconstruct.render",
    "reconstruct": "daemon.reconstruct.pipeline",
    "rectify_pair": "daemon.reconstruct.stereo_match",
    "render_views": "daemon.reconstruct.pipeline",
    "run_dense": "daemon.reconstruct.dense",
    "run_sparse": "daemon.reconstruct.sparse",
    "select_pairs": "daemon.reconstruct.sparse",
    "select_precise": "daemon.reconstruct.dense",
    "stereo_pairs": "daemon.reconstruct.dense",
    "thresholds_m": "daemon.reconstruct.score",
    "triangulation_angle_deg": "daemon.reconstruct.pair_quality",
    "truth_samples": "daemon.reconstruct.score",
    "views_from_manifest": "daemon.reconstruct.views",
    "views_from_plan": "daemon.reconstruct.views",
    "views_seeing": "daemon.reconstruct.subset",
    "vote_counts": "daemon.reconstruct.consistency",
    "write_ply": "daemon.reconstruct.pipeline",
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
