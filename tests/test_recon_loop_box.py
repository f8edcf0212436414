"""A few rendered photos of a textured box reconstruct (COLMAP sparse + OpenCV dense) to within
a bound of the truth (daemon.reconstruct.pipeline, end to end on real files)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from recon_loop_helpers import arc_views
from scene_helpers import box_scene

from daemon.reconstruct import (
    ReconstructParams,
    RenderParams,
    completeness_figure,
    error_figure,
    reconstruct,
)

pytest.importorskip("pycolmap")


def test_box_photos_reconstruct_close_to_the_truth(tmp_path: Path) -> None:
    scene = box_scene()  # 10 m box on a 40 x 40 m ground
    views = arc_views(8, 22.0, 14.0, 200.0, 10.0)  # 8 photos, 10 deg apart, 3.8 m baselines
    params = ReconstructParams(render=RenderParams(scale=0.08))  # 438 x 292 px
    out = reconstruct(scene, views, tmp_path, params)
    s = out.summary
    gsd = s["gsd_at_d_max_m"]  # 15 cm at this scale; the photos are at ~22 m: ~7.5 cm/px
    assert s["registration_rms_m"] < 0.1  # BA kept the cameras on their geotags
    sparse = out.sparse_evaluation.scores.overall
    assert s["n_sparse_points"] >= 100
    # 2-view tracks over 3.8 m at 22 m: 1 px of SIFT error is ~0.4 m in depth at 292 px height
    assert sparse["error_95_m"] < 4 * gsd
    dense = out.evaluation.scores.overall
    assert out.scored == "dense" and s["n_dense_points"] >= 5000
    assert dense["error_90_m"] < 3 * gsd and dense["error_95_m"] < 4 * gsd
    thr = out.evaluation.scores.thresholds_m
    # the photos see two walls, the roof and the ground around them: about 2/3 of the truth
    assert dense[f"completeness_{thr[-1]:.3f}"] > 0.5
    assert dense[f"completeness_{thr[-1]:.3f}"] > sparse[f"completeness_{thr[-1]:.3f}"]
    saved = json.loads((tmp_path / "scores.json").read_text())
    assert saved["scores"]["overall"]["error_95_m"] == pytest.approx(dense["error_95_m"])
    assert set(saved["stages"]) == {"render", "pairs", "sparse", "dense", "score"}
    for st in saved["stages"].values():
        assert set(st) == {"wall_s", "cpu_s", "peak_rss_mib"} and st["cpu_s"] > 0
    assert len(list((tmp_path / "images").glob("*.png"))) == 8
    assert (tmp_path / "dense.ply").stat().st_size > 12 * 5000
    assert error_figure(out.evaluation, tmp_path / "error.png").stat().st_size > 0
    assert completeness_figure(out.evaluation, tmp_path / "c.png").stat().st_size > 0
