"""Capture poses and the pinhole model of the photos: from a plan, or from a flown manifest.

Frames. A view is the planner's (``planner.recon.camera``): position ``pos_enu`` (metres, plan ENU),
heading ``yaw_rad`` (clockwise from north), gimbal pitch ``pitch_rad`` (negative down), no roll.
The photo uses the computer-vision camera frame (COLMAP's and OpenCV's): x right, y down, z
forward, so the rows of ``R_cam_from_world`` are (right, -up, forward) of ``planner.recon.camera``'s
basis, and ``x_cam = R (x_world - pos_enu)``.

Intrinsics: the planner's camera (``CameraParams``: Phantom 4 RTK, 8.8 mm on 13.2 x 8.8 mm,
5472 x 3648 px) scaled by ``scale`` (image size and focal length in pixels together, so the field
of view is unchanged and the GSD grows as 1 / scale); principal point at the image centre, no
distortion (a rendered pinhole).
"""

from __future__ import annotations

import csv
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from daemon.reconstruct.errors import ReconstructError
from planner.arrays import FloatArray
from planner.io import Plan
from planner.params import CameraParams
from planner.recon import camera_basis

log = logging.getLogger(__name__)

_MANIFEST_OK = ("ok", "virtual")  # camera_result values of a photo that was taken


@dataclass(frozen=True)
class View:
    """One photo's pose: ``name`` (file stem), ``pos_enu`` (3,) m, ``yaw_rad``, ``pitch_rad``."""

    name: str
    pos_enu: FloatArray
    yaw_rad: float
    pitch_rad: float

    def rotation_cam_from_world(self) -> FloatArray:
        """(3, 3) rows right, down, forward (see the module docstring)."""
        fwd, right, up = camera_basis(self.yaw_rad, self.pitch_rad)
        return np.stack([right, -up, fwd])

    def translation_cam_from_world(self) -> FloatArray:
        """(3,) ``t`` of ``x_cam = R x_world + t``."""
        return np.asarray(-self.rotation_cam_from_world() @ self.pos_enu)


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the rendered photos (pixels; centre of the top-left pixel at
    (0.5, 0.5) in the continuous image coordinates COLMAP uses)."""

    width_px: int
    height_px: int
    focal_px: float

    @property
    def cx(self) -> float:
        return self.width_px / 2.0

    @property
    def cy(self) -> float:
        return self.height_px / 2.0

    def matrix(self) -> FloatArray:
        """(3, 3) K for OpenCV's pixel-centre convention (centre of pixel (0, 0) at (0, 0))."""
        return np.array([[self.focal_px, 0.0, self.cx - 0.5],
                         [0.0, self.focal_px, self.cy - 0.5],
                         [0.0, 0.0, 1.0]])

    def gsd_m(self, distance_m: float) -> float:
        """Ground sampling distance (metres per pixel) at ``distance_m`` facing the camera."""
        return distance_m / self.focal_px


def intrinsics_for(params: CameraParams, scale: float) -> Intrinsics:
    """The planner's camera at ``scale`` times its resolution (0 < scale <= 1)."""
    if not 0.0 < scale <= 1.0:
        raise ReconstructError(f"scale must be in (0, 1], got {scale}")
    w = max(16, round(params.image_width_px * scale))
    h = max(16, round(params.image_height_px * scale))
    focal = params.focal_mm / params.sensor_width_mm * w
    return Intrinsics(width_px=w, height_px=h, focal_px=focal)


def views_from_plan(plan: Plan) -> list[View]:
    """Every planned capture, named ``<vehicle>_<index>``."""
    out = []
    for veh in plan.vehicles:
        for k, cap in enumerate(veh.captures):
            out.append(View(f"{veh.id}_{k:04d}", np.asarray(cap.pos_enu, dtype=np.float64),
                            float(cap.yaw_rad), float(cap.gimbal_pitch_rad)))
    if not out:
        raise ReconstructError("the plan has no captures")
    return out


def _num(row: dict[str, str], key: str) -> float:
    try:
        return float(row.get(key) or "nan")
    except ValueError:
        return math.nan


def views_from_manifest(path: Path) -> list[View]:
    """The photos a flight took (``fleet.mission.records`` captures.csv), at the flown poses: actual
    position, actual heading, commanded gimbal pitch. Rows whose camera did not fire, or with
    no flown position or heading, are skipped (logged)."""
    try:
        with path.open(encoding="utf-8", newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as e:
        raise ReconstructError(f"cannot read the capture manifest {path}: {e.strerror}") from e
    out: list[View] = []
    skipped = 0
    for row in rows:
        pos = np.array([_num(row, "actual_e_m"), _num(row, "actual_n_m"), _num(row, "actual_u_m")])
        yaw_deg = _num(row, "heading_deg")
        pitch_deg = _num(row, "gimbal_pitch_deg")
        if (row.get("camera_result") not in _MANIFEST_OK or not np.isfinite(pos).all()
                or not math.isfinite(yaw_deg) or not math.isfinite(pitch_deg)):
            skipped += 1
            continue
        name = f"{row.get('vehicle') or 'uav'}_{int(_num(row, 'index')):05d}"
        out.append(View(name, pos, math.radians(yaw_deg), math.radians(pitch_deg)))
    if skipped:
        log.warning("%s: %d capture rows skipped (camera did not fire, or no flown pose)",
                    path, skipped)
    if not out:
        raise ReconstructError(f"the capture manifest {path} has no usable photo")
    return out
