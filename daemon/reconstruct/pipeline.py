"""The whole loop for one set of photos: render -> sparse -> dense -> score, with stage figures.

``reconstruct(scene, views, out_dir, params)`` writes into ``out_dir``:

- ``images/<name>.png`` the rendered photos, ``poses.json`` their geotag poses;
- ``colmap/`` COLMAP's database, pair list and triangulated model;
- ``sparse.ply`` and ``dense.ply`` the clouds (ENU metres);
- ``scores.json``: the scores of the cloud scored (dense when it ran, else sparse), the scores
  of the sparse cloud, and per stage wall time and peak memory (``stages``).

Peak memory is the process's maximum resident set size after the stage (``resource``'s
ru_maxrss: monotone, so a stage's figure is the peak so far). Beside each stage's wall time is
its CPU time (``time.process_time``: every thread of the process, COLMAP's included), which
depends far less on what else the machine runs.
"""

from __future__ import annotations

import hashlib
import json
import logging
import resource
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from daemon.reconstruct.dense import run_dense
from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.params import ReconstructParams
from daemon.reconstruct.render import Renderer
from daemon.reconstruct.score import Evaluation, evaluate
from daemon.reconstruct.sparse import overlap_matrix, run_sparse, select_pairs
from daemon.reconstruct.views import Intrinsics, View, intrinsics_for
from planner import atomic
from planner.arrays import FloatArray
from planner.params import CameraParams
from planner.scene import Scene

log = logging.getLogger(__name__)


@dataclass
class StageLog:
    """Wall time (s), CPU time of the process's threads (s) and peak RSS (MiB) per stage, in
    order."""

    stages: dict[str, dict[str, float]] = field(default_factory=dict)

    @contextmanager
    def stage(self, name: str) -> Iterator[None]:
        t0 = time.perf_counter()
        cpu0 = time.process_time()
        try:
            yield
        finally:
            peak_mib = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
            self.stages[name] = {"wall_s": round(time.perf_counter() - t0, 3),
                                 "cpu_s": round(time.process_time() - cpu0, 3),
                                 "peak_rss_mib": round(peak_mib, 1)}
            log.info("stage %s: %.1f s", name, self.stages[name]["wall_s"])


@dataclass
class Outcome:
    """What one run produced: the evaluation of the scored cloud, which cloud that is, the
    sparse evaluation, the stage log, and the figures of scores.json."""

    evaluation: Evaluation
    scored: str
    sparse_evaluation: Evaluation
    stages: StageLog
    summary: dict[str, Any]


def write_ply(path: Path, points: FloatArray) -> None:
    """Binary little-endian PLY of (n, 3) points (float32 x, y, z), written atomically."""
    pts = np.ascontiguousarray(np.asarray(points, dtype="<f4").reshape(-1, 3))
    head = ("ply\nformat binary_little_endian 1.0\n"
            f"element vertex {len(pts)}\nproperty float x\nproperty float y\nproperty float z\n"
            "end_header\n").encode("ascii")
    atomic.write_bytes(path, head + pts.tobytes())


def _fingerprint(scene: Scene, v: View, intr: Intrinsics, params: ReconstructParams) -> str:
    key = json.dumps([scene.sha256, params.render.model_dump(mode="json"), intr.width_px,
                      intr.height_px, intr.focal_px, [float(x) for x in v.pos_enu], v.yaw_rad,
                      v.pitch_rad])
    return hashlib.sha256(key.encode()).hexdigest()


def render_views(scene: Scene, views: list[View], intr: Intrinsics, image_dir: Path,
                 params: ReconstructParams) -> list[np.ndarray]:
    """Render and write every photo; return the depth maps (for the pose-based pairing).

    A photo already in ``image_dir`` from the same scene, pose and render settings (its
    fingerprint in ``images/index.json``) is kept (rendering is deterministic): only its depth
    map is recomputed."""
    image_dir.mkdir(parents=True, exist_ok=True)
    index_path = image_dir / "index.json"
    try:
        index: dict[str, str] = json.loads(index_path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        index = {}
    renderer = Renderer(scene.mesh, params.render)
    depths = []
    reused = 0
    for v in views:
        fp = _fingerprint(scene, v, intr, params)
        png = image_dir / f"{v.name}.png"
        if index.get(v.name) == fp and png.is_file():
            depths.append(renderer.depth(v, intr))
            reused += 1
            continue
        r = renderer.render(v, intr)
        if not cv2.imwrite(str(png), r.image):
            raise ReconstructError(f"cannot write {png}", "render")
        index[v.name] = fp
        depths.append(r.depth_m)
        if len(index) % 20 == 0:
            atomic.write_text(index_path, json.dumps(index))
    atomic.write_text(index_path, json.dumps(index))
    if reused:
        log.info("render: %d of %d photos were already rendered", reused, len(views))
    return depths


def reconstruct(scene: Scene, views: list[View], out_dir: Path,
                params: ReconstructParams | None = None,
                camera: CameraParams | None = None,
                only_buildings: set[int] | None = None) -> Outcome:
    """Render, reconstruct and score ``views`` of ``scene`` into ``out_dir`` (scores over
    ``only_buildings`` when given, see ``score.evaluate``)."""
    params = params if params is not None else ReconstructParams()
    camera = camera if camera is not None else CameraParams()
    names = [v.name for v in views]
    if len(set(names)) != len(names):
        raise ReconstructError("two photos have the same name")
    out_dir.mkdir(parents=True, exist_ok=True)
    intr = intrinsics_for(camera, params.render.scale)
    gsd_m = intr.gsd_m(camera.d_max_m)
    log_ = StageLog()
    image_dir = out_dir / "images"
    atomic.write_text(out_dir / "poses.json", json.dumps(
        [{"name": v.name, "pos_enu": [float(x) for x in v.pos_enu], "yaw_rad": v.yaw_rad,
          "pitch_rad": v.pitch_rad} for v in views], indent=1))
    with log_.stage("render"):
        depths = render_views(scene, views, intr, image_dir, params)
    with log_.stage("pairs"):
        overlap = overlap_matrix(views, intr, depths, params.sparse.overlap_grid)
        pairs = select_pairs(overlap, params.sparse.pair_min_overlap,
                             params.sparse.pair_max_per_image)
        del depths
    with log_.stage("sparse"):
        sparse = run_sparse(views, intr, image_dir, out_dir / "colmap", pairs, params.sparse)
    write_ply(out_dir / "sparse.ply", sparse.points)
    dense_pts: FloatArray | None = None
    n_stereo = 0
    if params.dense.enabled:
        with log_.stage("dense"):
            dres = run_dense(views, intr, image_dir, sparse.cam_from_world, overlap,
                             sparse.points, gsd_m, params.dense)
        dense_pts = dres.points
        n_stereo = dres.n_pairs
        write_ply(out_dir / "dense.ply", dense_pts)
    with log_.stage("score"):
        sparse_ev = evaluate(scene, sparse.points, gsd_m, params.score, only_buildings)
        if dense_pts is not None and len(dense_pts):
            ev = evaluate(scene, dense_pts, gsd_m, params.score, only_buildings)
            scored = "dense"
        else:
            ev, scored = sparse_ev, "sparse"
    summary = {
        "scene": scene.name, "n_photos": len(views), "image_size_px": [intr.width_px,
                                                                       intr.height_px],
        "gsd_at_d_max_m": gsd_m, "n_pairs_matched": sparse.n_pairs,
        "n_pairs_verified": sparse.n_verified, "n_stereo_pairs": n_stereo,
        "registration_rms_m": sparse.registration_rms_m,
        "n_sparse_points": len(sparse.points),
        "n_dense_points": 0 if dense_pts is None else len(dense_pts),
        "only_buildings": None if only_buildings is None else sorted(only_buildings),
        "scored": scored, "scores": ev.scores.as_dict(),
        "sparse_scores": sparse_ev.scores.as_dict(), "stages": log_.stages,
        "params": params.model_dump(mode="json"),
    }
    atomic.write_text(out_dir / "scores.json", json.dumps(summary, indent=1, default=float))
    return Outcome(ev, scored, sparse_ev, log_, summary)
