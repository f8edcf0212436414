"""Close the loop: render a plan's (or a flown mission's) photos, reconstruct them with COLMAP
(pycolmap) and a CPU dense stage (OpenCV SGM), and score the model against the true mesh as the
paper does (Error 90 / 95, Completeness at GSD-scaled thresholds), per building and overall.

Modules: ``views`` (poses, intrinsics), ``texture`` + ``render`` (photos), ``sparse`` (COLMAP),
``dense`` (OpenCV stereo + fusion), ``score`` (metrics), ``figures`` (pictures), ``pipeline``
(the stages in order, with wall time and memory), ``source`` (plan file or mission directory).
"""

from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.params import (
    DenseParams,
    ReconstructParams,
    RenderParams,
    ScoreParams,
    SparseParams,
)
from daemon.reconstruct.pipeline import Outcome, reconstruct
from daemon.reconstruct.score import Evaluation, Scores, evaluate
from daemon.reconstruct.source import load_source
from daemon.reconstruct.views import Intrinsics, View, intrinsics_for

__all__ = [
    "DenseParams",
    "Evaluation",
    "Intrinsics",
    "Outcome",
    "ReconstructError",
    "ReconstructParams",
    "RenderParams",
    "ScoreParams",
    "Scores",
    "SparseParams",
    "View",
    "evaluate",
    "intrinsics_for",
    "load_source",
    "reconstruct",
]
