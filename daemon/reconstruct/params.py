"""Settings of the reconstruction loop (render, sparse, dense, score), one documented model.

The defaults are what the bench uses; every method scored is scored with the same settings.
"""

from __future__ import annotations

import math
from typing import Literal

from pydantic import BaseModel, ConfigDict, Field


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class RenderParams(_Model):
    """Photos: the planner's camera at ``scale`` of its resolution, solid-noise texture, Lambert
    shading under one sun."""

    scale: float = Field(0.25, gt=0, le=1, description="image size factor (1 = 5472 x 3648)")
    texture_wavelength_m: float = Field(4.0, gt=0, description="coarsest noise octave")
    texture_octaves: int = Field(8, ge=1, le=12, description="octaves, each half the last")
    texture_seed: int = 15
    sun_azimuth_deg: float = Field(135.0, description="clockwise from north")
    sun_elevation_deg: float = Field(50.0, gt=0, le=90)
    ambient: float = Field(0.45, ge=0, le=1, description="share of light on faces in shade")
    sky_grey: int = Field(235, ge=0, le=255, description="background (no hit) grey level")


class SparseParams(_Model):
    """pycolmap: SIFT, matching on pairs chosen from the known poses, triangulation from the
    known poses, bundle adjustment held to the geotags (``daemon.reconstruct.adjust``)."""

    max_features: int = Field(4096, ge=100, description="SIFT features per image")
    pair_min_overlap: float = Field(0.15, gt=0, le=1,
                                    description="share of a photo's surface seen by the other")
    pair_max_per_image: int = Field(12, ge=1, description="best-overlap partners per photo")
    overlap_grid: int = Field(24, ge=4, description="probe pixels per image side for overlap")
    bundle_adjust: bool = True
    geotag_sigma_m: float = Field(
        0.03, gt=0, description="position prior per axis in BA: the RTK aircraft's GNSS accuracy")
    min_image_points: int = Field(
        30, ge=0, description="a photo with fewer triangulated points keeps its geotag pose in BA")
    min_track_length: int = Field(2, ge=2, description="observations a kept 3D point needs")
    max_reprojection_px: float = Field(2.0, gt=0, description="filter after BA")
    min_triangulation_angle_deg: float = Field(
        2.0, ge=0, description="largest angle between a point's rays, at least (filter)")


class DenseParams(_Model):
    """OpenCV semi-global matching on rectified pairs, triangulated and fused on a voxel grid."""

    enabled: bool = True
    pairs_per_image: int = Field(2, ge=1, le=4, description="stereo partners per photo")
    min_base_depth_ratio: float = Field(0.04, gt=0, description="baseline / depth, lower bound")
    max_base_depth_ratio: float = Field(0.35, gt=0, description="baseline / depth, upper bound")
    max_view_angle_deg: float = Field(30.0, gt=0, le=90, description="between optical axes")
    preferred_base_depth_ratio: float = Field(
        0.15, gt=0, description="partners are ranked by how near their baseline / depth is to "
                                "this (log ratio), less their overlap (dense.stereo_pairs)")
    min_shared_sparse_points: int = Field(
        12, ge=3, description="sparse points a stereo pair must see in both rectified images "
                              "(they set its disparity range); partners with fewer are skipped")
    max_disparity_range_px: int = Field(
        256, ge=16, description="widest SGM disparity search (after the shift to the pair's "
                                "own minimum disparity); partners needing more are skipped")
    max_rect_area_ratio: float = Field(
        2.0, ge=0.25, description="rectified image area, at most this many photos' areas: each "
                                  "rectified photo is framed on its whole footprint at the "
                                  "photos' focal length, reduced to fit (stereo_match)")
    disparity_margin_px: int = Field(16, ge=0,
                                     description="widening of the sparse points' range, each side")
    min_disparity_px: float = Field(
        0.5, gt=0, description="a matched pixel's disparity must have the sign of a point in "
                               "front of both cameras and at least this size")
    # OpenCV's SGM modes: "sgbm" (MODE_SGBM) aggregates the costs along five paths, all from
    # the rows above, and on a surface whose depth changes down the image it lags towards
    # them: on town 12+17 every pair's walls came out ~0.5 px of disparity too near (11-14 cm
    # in front) and ground and roofs 0.3-0.5 px too far; "hh" (MODE_HH, eight paths, ~70 MB of
    # costs a pair at our sizes) removes it (walls within 1.1 cm; docs/benchmarks.md h-prov15)
    sgm_mode: Literal["sgbm", "hh"] = Field(
        "hh", description="SGM aggregation: 'hh' eight paths (unbiased on sloped surfaces), "
                          "'sgbm' OpenCV's single-pass five paths (the stage before 2026-12-25)")
    block_size_px: int = Field(5, ge=3, le=15)
    uniqueness_ratio: int = Field(12, ge=0, le=100)
    min_texture_std: float = Field(2.0, ge=0, description="grey std in the block, at least")
    max_incidence_deg: float = Field(
        90.0, gt=0, le=90,
        description="drop a point whose surface (normal from the pair's own points) is seen at a "
                    "larger angle from its normal; 90 keeps all")
    normal_step_px: int = Field(2, ge=1, le=8,
                                description="neighbour distance for those normals, rectified px")
    min_point_triangulation_deg: float = Field(
        0.0, ge=0, lt=90, description="drop a point whose two rays meet at a smaller angle")
    max_depth_error_per_px_gsd: float = Field(
        math.inf, gt=0,
        description="drop a point whose depth error per pixel of disparity (farther camera's "
                    "GSD there / sin(triangulation angle)) exceeds this many GSD at d_max")
    precision_ratio: float = Field(
        2.0, ge=1,
        description="in each cell keep the points within this factor of the best depth "
                    "precision there (daemon.reconstruct.pair_quality); inf: off")
    precision_cell_gsd: float = Field(6.5, gt=0, description="that cell's edge, GSD at d_max")
    precision_min_pairs: int = Field(
        3, ge=0, description="in each cell keep too the points of this many stereo pairs, the "
                             "most precise there (a pair's precision in a cell: its best point's), "
                             "so the fusion's vote has pairs to count (one more than "
                             "min_pairs_per_voxel: a pair need not reach every voxel of the "
                             "cell); 0: the ratio alone")
    min_consistent_pairs: int = Field(
        0, ge=0, description="other pairs whose depth maps must agree with a point "
                             "(daemon.reconstruct.consistency); 0: no check")
    consistency_rel_tol: float = Field(0.01, ge=0, description="depth agreement, share of z")
    consistency_abs_tol_m: float = Field(0.05, ge=0, description="depth agreement, plus metres")
    fuse_voxel_gsd: float = Field(1.0, gt=0, description="fusion voxel edge, in GSD at d_ref")
    min_pairs_per_voxel: int = Field(2, ge=1, description="stereo pairs that must agree")
    max_points: int = Field(3_000_000, ge=1000, description="cap on the fused cloud")


class ScoreParams(_Model):
    """Paper's metrics. Thresholds are multiples of the photos' GSD at ``d_ref_m`` (the paper:
    0.02 / 0.05 / 0.075 m at its scale; here 1 / 2.5 / 3.75 x 2 GSD at the planner's d_max)."""

    thresholds_gsd: tuple[float, ...] = (2.0, 5.0, 7.5)
    samples_per_m2: float = Field(4.0, gt=0, description="true-surface samples for completeness")
    sample_seed: int = 1015
    max_error_points: int = Field(50_000, ge=1000,
                                  description="cloud subsample (seeded) for the error percentiles")
    ground_margin_m: float = Field(5.0, ge=0,
                                   description="ground scored within this of a building")


class ReconstructParams(_Model):
    render: RenderParams = RenderParams()
    sparse: SparseParams = SparseParams()
    dense: DenseParams = DenseParams()
    score: ScoreParams = ScoreParams()
