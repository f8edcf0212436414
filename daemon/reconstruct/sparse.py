"""Sparse reconstruction with COLMAP (pycolmap 4): SIFT, pose-guided matching, triangulation from
the known poses, bundle adjustment, geo-registration onto the geotags.

This is COLMAP's "reconstruct from known camera poses" workflow, as photogrammetry with RTK
geotags runs it:

1. ``pycolmap.extract_features``: SIFT on the CPU, one shared PINHOLE camera (the planner's
   intrinsics at the render scale, ``views.intrinsics_for``);
2. pairs from the known poses: photo ``j`` is a partner of ``i`` when at least
   ``pair_min_overlap`` of a grid of ``i``'s pixels land, unoccluded, inside ``j`` (probe depths
   from the proxy mesh, which is also what the planner plans on); each photo keeps its
   ``pair_max_per_image`` best partners. ``pycolmap.match_image_pairs`` matches exactly these
   pairs and verifies them geometrically (two-view geometry, RANSAC);
3. ``pycolmap.triangulate_points`` on a reconstruction whose frames carry the geotag poses;
4. bundle adjustment held to the geotags (``daemon.reconstruct.adjust``: position priors of the
   RTK's accuracy on every camera, poses of photos with too few points held; intrinsics fixed;
   it replaced free BA + one similarity onto the geotags, under which weakly tied photos
   drifted and dragged the rest, 0.50 m RMS on the demo); points whose mean reprojection error
   exceeds ``max_reprojection_px``, with fewer than ``min_track_length`` observations, or whose
   rays meet at less than ``min_triangulation_angle_deg`` (poorly conditioned depth) are dropped.

Array contracts: ``depth_probes`` (n_views,) of (h, w) float32 optical-axis depths (NaN none) at
``probe_step`` pixel stride; points (n, 3) metres ENU.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from daemon.reconstruct.adjust import adjust_to_geotags
from daemon.reconstruct.errors import ReconstructError
from daemon.reconstruct.params import SparseParams
from daemon.reconstruct.views import Intrinsics, View
from planner.arrays import FloatArray

log = logging.getLogger(__name__)

_DEPTH_REL_TOL = 0.02  # a probe is seen by j when its depth there agrees within 2 % + 5 cm
_DEPTH_ABS_TOL_M = 0.05


def overlap_matrix(views: list[View], intr: Intrinsics, depths: list[np.ndarray],
                   grid: int) -> FloatArray:
    """(n, n) share of photo i's probe pixels (a grid x grid lattice) seen unoccluded by j.
    ``depths``: full-resolution depth maps (H, W) float32, NaN where nothing is hit."""
    n = len(views)
    us = ((np.arange(grid) + 0.5) * intr.width_px / grid).astype(int)
    vs = ((np.arange(grid) + 0.5) * intr.height_px / grid).astype(int)
    uu, vv = np.meshgrid(us, vs)
    uu, vv = uu.ravel(), vv.ravel()
    kinv = np.linalg.inv(intr.matrix())
    rays_cam = (kinv @ np.stack([uu, vv, np.ones_like(uu)]).astype(float)).T  # z = 1
    rot = [v.rotation_cam_from_world() for v in views]
    out = np.zeros((n, n))
    for i, vi in enumerate(views):
        z = depths[i][vv, uu].astype(np.float64)
        ok = np.isfinite(z)
        if not ok.any():
            continue
        world = (rays_cam[ok] * z[ok, None]) @ rot[i] + vi.pos_enu
        for j, vj in enumerate(views):
            if j == i:
                continue
            pc = (world - vj.pos_enu) @ rot[j].T
            front = pc[:, 2] > 0.1
            if not front.any():
                continue
            pix = (intr.matrix() @ pc[front].T).T
            px = np.round(pix[:, 0] / pix[:, 2]).astype(int)
            py = np.round(pix[:, 1] / pix[:, 2]).astype(int)
            inside = (px >= 0) & (px < intr.width_px) & (py >= 0) & (py < intr.height_px)
            zj = np.full(px.size, np.nan)
            zj[inside] = depths[j][py[inside], px[inside]]
            zc = pc[front, 2]
            seen = inside & (np.abs(zj - zc) <= _DEPTH_REL_TOL * zc + _DEPTH_ABS_TOL_M)
            out[i, j] = seen.sum() / ok.sum()
    return out


def select_pairs(overlap: FloatArray, min_overlap: float,
                 max_per_image: int) -> list[tuple[int, int]]:
    """Unordered pairs (i < j): each photo's ``max_per_image`` best partners by the symmetric
    overlap min(o_ij, o_ji), those at least ``min_overlap``."""
    sym = np.minimum(overlap, overlap.T)
    np.fill_diagonal(sym, 0.0)
    pairs: set[tuple[int, int]] = set()
    for i in range(len(sym)):
        order = np.argsort(-sym[i], kind="stable")[:max_per_image]
        for j in order:
            if sym[i, j] >= min_overlap:
                pairs.add((min(i, int(j)), max(i, int(j))))
    return sorted(pairs)


@dataclass
class SparseResult:
    """points (n, 3) ENU; point_error_px (n,) mean reprojection error; track_length (n,);
    cam_from_world: name -> (3, 4) refined pose (after geo-registration); n_pairs matched,
    n_verified pairs; registration_rms_m: RMS of the adjusted camera centres from the geotags."""

    points: FloatArray
    point_error_px: FloatArray
    track_length: np.ndarray
    cam_from_world: dict[str, FloatArray]
    n_pairs: int
    n_verified: int
    registration_rms_m: float


def run_sparse(views: list[View], intr: Intrinsics, image_dir: Path, work_dir: Path,
               pairs: list[tuple[int, int]], params: SparseParams) -> SparseResult:
    """Run COLMAP on the photos ``<image_dir>/<view.name>.png`` (see the module docstring)."""
    import pycolmap

    if not pairs:
        raise ReconstructError("no pair of photos sees common surface", "sparse")
    work_dir.mkdir(parents=True, exist_ok=True)
    db_path = work_dir / "database.db"
    if db_path.exists():
        db_path.unlink()
    names = [f"{v.name}.png" for v in views]
    f, cx, cy = intr.focal_px, intr.cx, intr.cy
    reader = pycolmap.ImageReaderOptions(camera_model="PINHOLE",
                                         camera_params=f"{f},{f},{cx},{cy}")
    extract = pycolmap.FeatureExtractionOptions()
    extract.sift.max_num_features = params.max_features
    extract.num_threads = -1
    pycolmap.extract_features(db_path, image_dir, image_names=names,
                              camera_mode=pycolmap.CameraMode.SINGLE, reader_options=reader,
                              extraction_options=extract, device=pycolmap.Device.cpu)
    pair_file = work_dir / "pairs.txt"
    pair_file.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in pairs),
                         encoding="utf-8")
    pycolmap.match_image_pairs(db_path,
                               pairing_options=pycolmap.ImportedPairingOptions(
                                   match_list_path=pair_file),
                               device=pycolmap.Device.cpu)
    with pycolmap.Database.open(db_path) as db:
        cams = db.read_all_cameras()
        imgs = db.read_all_images()
        n_verified = int(db.num_verified_image_pairs())
    by_name = {f"{v.name}.png": v for v in views}
    rec = pycolmap.Reconstruction()
    for cam in cams:
        rec.add_camera_with_trivial_rig(cam)
    for im in imgs:
        v = by_name[im.name]
        pose = pycolmap.Rigid3d(pycolmap.Rotation3d(v.rotation_cam_from_world()),
                                v.translation_cam_from_world().reshape(3, 1))
        rec.add_image_with_trivial_frame(
            pycolmap.Image(name=im.name, camera_id=im.camera_id, image_id=im.image_id), pose)
    tri_dir = work_dir / "triangulated"
    tri_dir.mkdir(exist_ok=True)
    opts = pycolmap.IncrementalPipelineOptions()
    rec = pycolmap.triangulate_points(rec, db_path, image_dir, tri_dir, options=opts)
    log.info("sparse: %d points triangulated from %d photos, %d verified pairs",
             rec.num_points3D(), rec.num_reg_images(), n_verified)
    if rec.num_points3D() == 0:
        raise ReconstructError("triangulation gave no 3D point (no verified matches?)", "sparse")
    rms = float("nan")
    if params.bundle_adjust:
        rms = adjust_to_geotags(rec, by_name, params)
    return _collect(rec, params, len(pairs), n_verified, rms)


def _collect(rec: object, params: SparseParams, n_pairs: int, n_verified: int,
             rms: float) -> SparseResult:
    import pycolmap

    assert isinstance(rec, pycolmap.Reconstruction)
    centers = {int(i): np.asarray(img.projection_center()) for i, img in rec.images.items()
               if img.has_pose}
    pts, err, tl, ang = [], [], [], []
    for p in rec.points3D.values():
        xyz_p = np.asarray(p.xyz)
        pts.append(xyz_p)
        err.append(float(p.error))
        tl.append(int(p.track.length()))
        rays = np.array([centers[int(el.image_id)] - xyz_p for el in p.track.elements
                         if int(el.image_id) in centers]).reshape(-1, 3)
        rays /= np.maximum(np.linalg.norm(rays, axis=1, keepdims=True), 1e-12)
        cos_min = float(np.min(rays @ rays.T)) if len(rays) > 1 else 1.0
        ang.append(math.degrees(math.acos(max(-1.0, min(1.0, cos_min)))))
    xyz = np.array(pts).reshape(-1, 3)
    e = np.array(err)
    t = np.array(tl, dtype=np.int64)
    keep = (e <= params.max_reprojection_px) & (t >= params.min_track_length) & \
        (np.array(ang) >= params.min_triangulation_angle_deg)
    poses = {}
    for img in rec.images.values():
        if img.has_pose:
            poses[img.name.removesuffix(".png")] = np.asarray(img.cam_from_world().matrix())
    return SparseResult(xyz[keep], e[keep], t[keep], poses, n_pairs, n_verified, rms)
