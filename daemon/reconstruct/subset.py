"""Scoring a part of a scene: some buildings, and only the photos that see them.

For benchmarks on scenes too large to reconstruct whole here (town: 1600-1900 photos per plan),
every method is cut the same way: the buildings ``ids`` (``score.building_ids``), and of each
plan the photos that see at least ``min_share`` of those buildings' surface samples (inside the
image, in front, unoccluded: a ray cast from the camera reaches the sample). Scores are then
taken over those buildings (and the ground assigned to them) only.

Array contracts: views as ``views.View``; probe points (n, 3) metres ENU.
"""

from __future__ import annotations

import numpy as np

from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.params import ScoreParams
from daemon.reconstruct.render import Renderer
from daemon.reconstruct.score import building_ids, truth_samples
from daemon.reconstruct.views import Intrinsics, View
from planner.scene import Scene

_OCCLUSION_SLACK_M = 0.05


def views_seeing(scene: Scene, views: list[View], ids: set[int], intr: Intrinsics,
                 min_share: float, params: ScoreParams | None = None) -> list[View]:
    """The views that see at least ``min_share`` of buildings ``ids``' truth samples."""
    params = params if params is not None else ScoreParams()
    fb = building_ids(scene)
    unknown = ids - set(int(b) for b in np.unique(fb) if b >= 0)
    if unknown:
        raise ReconstructError(f"no building {sorted(unknown)} in scene {scene.name} "
                               f"(it has {int(fb.max()) + 1})")
    truth = truth_samples(scene, params, fb)
    pts = truth.points[np.isin(truth.building, list(ids)) & (truth.points[:, 2] > 0.0)]
    if len(pts) == 0:
        raise ReconstructError("the chosen buildings have no surface sample")
    renderer = Renderer(scene.mesh)
    k = intr.matrix()
    out = []
    for v in views:
        pc = (pts - v.pos_enu) @ v.rotation_cam_from_world().T
        front = pc[:, 2] > 0.1
        uv = pc[front] @ k.T
        uv = uv[:, :2] / uv[:, 2:]
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < intr.width_px) & (uv[:, 1] >= 0) & \
            (uv[:, 1] < intr.height_px)
        cand = pts[front][inside]
        if len(cand) < min_share * len(pts):
            continue
        vec = cand - v.pos_enu
        dist = np.linalg.norm(vec, axis=1)
        _, t = renderer.first_hits(np.broadcast_to(v.pos_enu, vec.shape).copy(),
                                   vec / dist[:, None])
        seen = np.isfinite(t) & (t >= dist - _OCCLUSION_SLACK_M)
        if seen.sum() >= min_share * len(pts):
            out.append(v)
    return out
