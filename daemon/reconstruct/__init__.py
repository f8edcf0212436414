"""Close the loop: render a plan's (or a flown mission's) photos, reconstruct them with COLMAP
(pycolmap) and a CPU dense stage (OpenCV SGM), and score the model against the true mesh as the
paper does (Error 90 / 95, Completeness at GSD-scaled thresholds), per building and overall.

Modules: ``views`` (poses, intrinsics), ``texture`` + ``render`` (photos), ``sparse`` (COLMAP),
``dense`` (OpenCV stereo + fusion), ``score`` (metrics), ``figures`` (pictures), ``pipeline``
(the stages in order, with wall time and memory), ``source`` (plan file or mission directory).
"""

# The public face of daemon.reconstruct: written by faces.py (kept outside the repository); re-run
# it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.reconstruct.dense import DenseResult, run_dense, stereo_pairs
    from daemon.reconstruct.errors import ReconstructError
    from daemon.reconstruct.figures import completeness_figure, error_figure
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
    "building_ids",
    "completeness_figure",
    "error_figure",
    "evaluate",
    "intrinsics_for",
    "load_source",
    "overlap_matrix",
    "pixel_rays",
    "reconstruct",
    "render_views",
    "run_dense",
    "run_sparse",
    "select_pairs",
    "stereo_pairs",
    "thresholds_m",
    "truth_samples",
    "views_from_manifest",
    "views_from_plan",
    "views_seeing",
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
    "building_ids": "daemon.reconstruct.score",
    "completeness_figure": "daemon.reconstruct.figures",
    "error_figure": "daemon.reconstruct.figures",
    "evaluate": "daemon.reconstruct.score",
    "intrinsics_for": "daemon.reconstruct.views",
    "load_source": "daemon.reconstruct.source",
    "overlap_matrix": "daemon.reconstruct.sparse",
    "pixel_rays": "daemon.reconstruct.render",
    "reconstruct": "daemon.reconstruct.pipeline",
    "render_views": "daemon.reconstruct.pipeline",
    "run_dense": "daemon.reconstruct.dense",
    "run_sparse": "daemon.reconstruct.sparse",
    "select_pairs": "daemon.reconstruct.sparse",
    "stereo_pairs": "daemon.reconstruct.dense",
    "thresholds_m": "daemon.reconstruct.score",
    "truth_samples": "daemon.reconstruct.score",
    "views_from_manifest": "daemon.reconstruct.views",
    "views_from_plan": "daemon.reconstruct.views",
    "views_seeing": "daemon.reconstruct.subset",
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
