"""Bundle adjustment held to the geotags, as a survey with RTK geotags runs it.

Why: with free poses (COLMAP's plain ``bundle_adjustment``, then one similarity back onto the
geotags) a photo that shares only a handful of triangulated points with the others is free to
drift, and the least-squares similarity spreads its error over every camera. On building 1 of
``demo`` (scale 0.08, issue 15) ours had one photo with 4 points that moved 5.8 m and turned
1.1 deg, one with 0 points moved 1.3 m by the similarity alone, and every other camera followed
by 0.2-0.3 m (similarity scale 1.023): 0.50 m RMS from the geotags, against 0.04-0.06 m for the
baselines, whose photos all see many points. The dense stage works from these poses, so
Error 95's tail followed. It was not the gimbal pitches (-20 deg photos drifted as the -45 deg
ones once the weak photos were removed from the fit) nor wrong pairs (the verified matches are
geometric), but the photos with few points.

What (the same for every method):

1. **Position priors**: every camera centre is tied to its geotag with a Gaussian prior of
   ``geotag_sigma_m`` per axis (``pycolmap.create_pose_prior_bundle_adjuster``, COLMAP's
   GPS-prior BA): the RTK aircraft's GNSS accuracy (Phantom 4 RTK: 1 cm + 1 ppm horizontal,
   1.5 cm + 1 ppm vertical; 3 cm leaves room for the trigger latency). The priors fix the gauge
   in the geotag frame, so no similarity follows.
2. **Weak photos held**: a photo with fewer than ``min_image_points`` triangulated observations
   cannot determine its own orientation; its pose is held at the geotag pose (constant in the
   BA) rather than let the few points turn it. Its points are still refined.

``registration_rms_m`` is the RMS distance of the adjusted camera centres from their geotags.
"""

from __future__ import annotations

import logging

import numpy as np

from daemon.reconstruct.params import SparseParams
from daemon.reconstruct.views import View

log = logging.getLogger(__name__)


def adjust_to_geotags(rec: object, by_name: dict[str, View], params: SparseParams) -> float:
    """Bundle-adjust ``rec`` (a ``pycolmap.Reconstruction`` whose images are named
    ``<view.name>.png`` and posed at their geotags) in place, intrinsics fixed, positions tied
    to the geotags, weak photos held (module docstring). Returns the RMS (m) of the adjusted
    camera centres from the geotags (NaN without posed images)."""
    import pycolmap

    assert isinstance(rec, pycolmap.Reconstruction)
    ba = pycolmap.BundleAdjustmentOptions()
    ba.refine_focal_length = False
    ba.refine_principal_point = False
    ba.refine_extra_params = False
    ba.print_summary = False
    cfg = pycolmap.BundleAdjustmentConfig()
    priors = []
    cov = np.eye(3) * params.geotag_sigma_m ** 2
    held = []
    for image_id, img in rec.images.items():
        if not img.has_pose:
            continue
        cfg.add_image(image_id)
        if img.num_points3D < params.min_image_points:
            cfg.set_constant_rig_from_world_pose(img.frame_id)
            held.append(img.name)
        prior = pycolmap.PosePrior(
            position=np.asarray(by_name[img.name].pos_enu, dtype=float),
            position_covariance=cov,
            coordinate_system=pycolmap.PosePriorCoordinateSystem.CARTESIAN)
        prior.corr_data_id = img.data_id
        priors.append(prior)
    if not priors:
        return float("nan")
    if held:
        log.info("bundle adjustment: %d of %d photos have fewer than %d points: poses held at "
                 "their geotags (%s)", len(held), len(priors), params.min_image_points,
                 ", ".join(sorted(held)[:8]))
    adjuster = pycolmap.create_pose_prior_bundle_adjuster(
        ba, pycolmap.PosePriorBundleAdjustmentOptions(), cfg, priors, rec)
    summary = adjuster.solve()
    log.info("bundle adjustment: %s", getattr(summary, "termination_type", summary))
    names = [img.name for img in rec.images.values() if img.has_pose]
    after = np.array([np.asarray(rec.find_image_with_name(n).projection_center())
                      for n in names])
    tgt = np.array([by_name[n].pos_enu for n in names])
    return float(np.sqrt(np.mean(np.sum((after - tgt) ** 2, axis=1))))
