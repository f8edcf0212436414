"""What a viewpoint is made of: the camera (``CameraParams``: field of view, gimbal range, the
ground sampling distance that gives d_max) and the surface samples and candidate viewpoints
(``SamplingParams``, paper 3.1.1).

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_deg`` degrees, ``_mps`` m/s,
``_mps2`` m/s^2, ``_dps`` degrees per second.
"""

from __future__ import annotations

from pydantic import Field, model_validator

from planner.params.base import _Model

__all__ = ["CameraParams", "SamplingParams"]


class CameraParams(_Model):
    """Camera like a DJI Phantom 4 RTK: 8.8 mm lens on a 1-inch (13.2 x 8.8 mm) 20 MP sensor.

    d_max (paper eq. 4) is derived from the target ground sampling distance:
    ``d_max = gsd * focal / pixel_pitch``. With 1.2 cm/px this gives about 43.8 m.
    """

    focal_mm: float = Field(8.8, gt=0)
    sensor_width_mm: float = Field(13.2, gt=0)
    sensor_height_mm: float = Field(8.8, gt=0)
    image_width_px: int = Field(5472, gt=0)
    image_height_px: int = Field(3648, gt=0)
    hfov_deg: float = Field(73.7, gt=1, lt=179)
    vfov_deg: float = Field(53.1, gt=1, lt=179)
    target_gsd_m: float = Field(0.012, gt=0, description="ground sampling distance at d_max")
    d_max_override_m: float | None = Field(None, gt=0, description="use this d_max instead")
    max_incidence_deg: float = Field(85.0, gt=0, le=90)
    gimbal_pitch_min_deg: float = Field(-90.0, ge=-90, le=0)
    gimbal_pitch_max_deg: float = Field(0.0, ge=-90, le=30)
    # Discrete view-direction set used by the contribution query: yaw x gimbal pitch.
    n_yaw: int = Field(8, ge=1, le=72)
    pitch_set_deg: tuple[float, ...] = (-20.0, -45.0, -70.0, -90.0)

    @property
    def d_max_m(self) -> float:
        if self.d_max_override_m is not None:
            return self.d_max_override_m
        pixel_pitch_mm = self.sensor_width_mm / self.image_width_px
        return self.target_gsd_m * self.focal_mm / pixel_pitch_mm

    @model_validator(mode="after")
    def _check_pitch(self) -> CameraParams:
        if self.gimbal_pitch_min_deg > self.gimbal_pitch_max_deg:
            raise ValueError("gimbal_pitch_min_deg must not exceed gimbal_pitch_max_deg")
        for p in self.pitch_set_deg:
            if not self.gimbal_pitch_min_deg <= p <= self.gimbal_pitch_max_deg:
                raise ValueError(f"pitch_set_deg value {p} is outside the gimbal range")
        return self


class SamplingParams(_Model):
    """Surface samples S and candidate viewpoints V_candi.

    Default density 0.35 samples/m^2 of building surface (about one per 1.7 x 1.7 m), which gives
    over 20,000 samples on `school`; ground within ``ground_margin_m`` of a building is sampled,
    ground farther away is skipped (it is not what the mission reconstructs).
    """

    density_per_m2: float = Field(0.35, gt=0)
    count: int | None = Field(None, gt=0, description="fixed count instead of density")
    ground_margin_m: float | None = Field(15.0, ge=0, description="None samples all ground")
    footprint_margin_m: float = Field(20.0, ge=0, description="flight volume beyond the mesh")
    min_alt_m: float = Field(8.0, gt=0, description="lowest candidate above ground")
    max_alt_above_top_m: float = Field(20.0, ge=0, description="highest candidate above the top")
    spacing_factor: float = Field(
        0.8, gt=0.1, le=2.0, description="lattice spacing = spacing_factor * r_neib"
    )
    clearance_voxel_m: float = Field(1.0, gt=0.05, description="distance-field resolution")
    seed: int = 0
    # planner-scene (helper A1) additions; see planner.scene.sampling, planner.scene.space.
    hidden_probe_m: float = Field(
        0.05, gt=0, description="a sample is hidden (dropped) when the point this far off its "
        "surface along the normal is inside solid (bottom caps, faces inside other bodies)")
    field_point_spacing_factor: float = Field(
        0.34, gt=0.05, le=1.0,
        description="surface points that mark field voxels are this * voxel apart")
    field_max_voxels: int = Field(
        12_000_000, ge=1000, description="coarsen the clearance field beyond this many voxels")
    field_pad_m: float = Field(
        5.0, ge=0, description="field extends this far beyond the candidate flight volume")
    inside_rays: int = Field(
        5, ge=1, le=9, description="rays voting on 'inside solid' (planner.scene.space)")
