"""Bundle adjustment held to the geotags (daemon.reconstruct.adjust) on a real pycolmap model:
a photo that shares only a few points with the others keeps its geotag pose even when those
points pull it away, and the well-tied photos stay within the GNSS accuracy of their geotags."""

from __future__ import annotations

import math

import numpy as np
import pytest
from recon_loop_helpers import arc_views, look_at

from daemon.reconstruct import SparseParams, View, adjust_to_geotags

pycolmap = pytest.importorskip("pycolmap")

_F_PX, _W_PX, _H_PX = 300.0, 400, 300
_WEAK_TURN_RAD = math.radians(2.0)  # the weak photo's few matches agree with a pose 2 deg off


def _rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _project(v: View, rot: np.ndarray, xyz: np.ndarray) -> np.ndarray:
    pc = (xyz - v.pos_enu) @ rot.T
    return np.stack([_F_PX * pc[:, 0] / pc[:, 2] + _W_PX / 2,
                     _F_PX * pc[:, 1] / pc[:, 2] + _H_PX / 2], axis=1)


def _model(views: list[View], weak: View, xyz: np.ndarray, rng: np.random.Generator) -> object:
    """Photos posed at their geotags; the strong ones see every point (0.3 px noise), ``weak``
    sees 4 of them as a camera turned by ``_WEAK_TURN_RAD`` about its optical axis would."""
    rec = pycolmap.Reconstruction()
    cam = pycolmap.Camera(model="PINHOLE", width=_W_PX, height=_H_PX,
                          params=[_F_PX, _F_PX, _W_PX / 2, _H_PX / 2], camera_id=1)
    rec.add_camera_with_trivial_rig(cam)
    tracks = [pycolmap.Track() for _ in xyz]
    for image_id, v in enumerate([*views, weak], start=1):
        rot = v.rotation_cam_from_world()
        if v is weak:
            seen = np.arange(4)
            uv = _project(v, _rot_z(_WEAK_TURN_RAD) @ rot, xyz[seen])
        else:
            seen = np.arange(len(xyz))
            uv = _project(v, rot, xyz) + rng.normal(0.0, 0.3, (len(xyz), 2))
        pts2d = [pycolmap.Point2D(xy=np.asarray(p, dtype=float)) for p in uv]
        img = pycolmap.Image(name=f"{v.name}.png", points2D=pts2d, camera_id=1,
                             image_id=image_id)
        rec.add_image_with_trivial_frame(
            img, pycolmap.Rigid3d(pycolmap.Rotation3d(rot),
                                  v.translation_cam_from_world().reshape(3, 1)))
        for k, p in enumerate(seen):
            tracks[int(p)].add_element(image_id, k)
    for p, tr in zip(xyz, tracks, strict=True):
        rec.add_point3D(p, tr, np.zeros(3, dtype=np.uint8))
    return rec


def test_a_weakly_tied_photo_keeps_its_geotag_pose() -> None:
    rng = np.random.default_rng(15)
    views = arc_views(5, 22.0, 14.0, 200.0, 10.0)
    weak = look_at("weak", (0.0, -24.0, 12.0), (0.0, 0.0, 5.0))
    xyz = rng.uniform((-4.0, -4.0, 1.0), (4.0, 4.0, 9.0), (60, 3))
    rec = _model(views, weak, xyz, rng)
    params = SparseParams()
    assert params.min_image_points > 4  # the weak photo is below the bar
    by_name = {f"{v.name}.png": v for v in [*views, weak]}
    rms_m = adjust_to_geotags(rec, by_name, params)
    adjusted = rec.find_image_with_name("weak.png")
    rot = np.asarray(adjusted.cam_from_world().rotation.matrix())
    turn_rad = math.acos(min(1.0, (np.trace(rot @ weak.rotation_cam_from_world().T) - 1) / 2))
    assert math.degrees(turn_rad) < 1e-3  # held, not turned towards its 4 points' 2 deg
    assert np.linalg.norm(np.asarray(adjusted.projection_center()) - weak.pos_enu) < 1e-6
    for v in views:  # well tied: within 3 sigma of the RTK prior
        c = np.asarray(rec.find_image_with_name(f"{v.name}.png").projection_center())
        assert np.linalg.norm(c - v.pos_enu) < 3 * params.geotag_sigma_m
    assert rms_m < params.geotag_sigma_m
    err = [float(p.error) for p in rec.points3D.values()]
    assert np.median(err) < 1.0  # the points were refined onto the strong photos' rays
