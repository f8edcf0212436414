"""Capture poses for the reconstruction loop: a flown manifest, the camera model, CLI errors."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from daemon.cli import main
from daemon.reconstruct import ReconstructError, View, intrinsics_for, views_from_manifest
from fleet.mission import CAPTURE_FIELDS
from planner.params import CameraParams
from planner.recon import Camera


def _row(i: int, **kw: object) -> dict[str, object]:
    row: dict[str, object] = {k: "" for k in CAPTURE_FIELDS}
    row.update(index=i, vehicle="uav1", actual_e_m=1.0 + i, actual_n_m=2.0, actual_u_m=30.0,
               heading_deg=90.0, gimbal_pitch_deg=-45.0, camera_result="ok")
    row.update(kw)
    return row


def test_manifest_gives_flown_poses_and_skips_failed_photos(tmp_path: Path) -> None:
    path = tmp_path / "captures.csv"
    rows = [_row(0), _row(1, camera_result="timeout"), _row(2, actual_e_m="nan"),
            _row(3, heading_deg=""), _row(4, camera_result="virtual")]
    with path.open("w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=CAPTURE_FIELDS)
        w.writeheader()
        w.writerows(rows)
    views = views_from_manifest(path)
    assert [v.name for v in views] == ["uav1_00000", "uav1_00004"]
    np.testing.assert_allclose(views[1].pos_enu, [5.0, 2.0, 30.0])
    assert views[0].yaw_rad == pytest.approx(math.pi / 2)
    assert views[0].pitch_rad == pytest.approx(-math.pi / 4)


def test_empty_manifest_is_an_error(tmp_path: Path) -> None:
    path = tmp_path / "captures.csv"
    path.write_text(",".join(CAPTURE_FIELDS) + "\n")
    with pytest.raises(ReconstructError, match="no usable photo"):
        views_from_manifest(path)


def test_projection_agrees_with_the_planner_camera() -> None:
    """A point projects inside the rendered image exactly when the planner's camera has it in
    its field of view (same pose conventions, same field of view)."""
    params = CameraParams()
    intr = intrinsics_for(params, 0.1)
    cam = Camera(params)
    v = View("a", np.array([3.0, -4.0, 20.0]), math.radians(30.0), math.radians(-50.0))
    rng = np.random.default_rng(5)
    pts = rng.uniform([-40, -40, 0], [40, 40, 15], size=(4000, 3))
    pc = (pts - v.pos_enu) @ v.rotation_cam_from_world().T
    uv = pc @ intr.matrix().T
    u, w = uv[:, 0] / uv[:, 2] + 0.5, uv[:, 1] / uv[:, 2] + 0.5
    inside = (pc[:, 2] > 0) & (u >= 0) & (u <= intr.width_px) & (w >= 0) & (w <= intr.height_px)
    fov = cam.in_fov(v.pos_enu, v.yaw_rad, v.pitch_rad, pts)
    # the planner's vfov (53.1 deg) is rounded from the sensor's 8.8 / 13.2 aspect: allow a rim
    assert (inside == fov).mean() > 0.99


def test_cli_names_a_missing_source(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    rc = main(["reconstruct", str(tmp_path / "nope.json"), "-o", str(tmp_path / "out")])
    assert rc == 2
    assert "no such plan file or mission directory" in capsys.readouterr().err
