"""The reconstructability heuristic and what follows from it: ``ReconParams`` (paper eq. 1-8, 15,
the termination measure and the surface groups' stop rule) and ``RlmParams`` (the
reconstructability loss map and task localisation, paper 3.1.2, eq. 9).
"""

from __future__ import annotations

import logging
import math
from typing import Any

from pydantic import Field, model_validator

from planner.params.base import _Model

__all__ = ["ReconParams", "RlmParams"]

log = logging.getLogger(__name__)

#: RlmParams keys of the ring of group tasks that the pass replaced (2026-12-24,
#: planner.mission.group_pass): every older plan file records them and a config may set them,
#: so they are accepted and ignored (any other unknown key is still an error)
_RETIRED_RLM_KEYS = ("group_task_points", "group_task_ring_factor")


class ReconParams(_Model):
    """Reconstructability heuristic (paper eq. 1-8, 15) and termination measure."""

    k1: float = 32.0
    alpha1_rad: float = math.pi / 16
    k2: float = 8.0
    alpha2_rad: float = math.pi / 4
    h_max: float = Field(20.0, gt=0)
    k3: float = Field(0.24, gt=0)
    k7: float = Field(0.4, ge=0, description="coverage weight, eq. 15")
    good_h: float = Field(12.0, gt=0, description="h' at which a surface point counts as covered")
    target_fraction: float = Field(0.92, gt=0, le=1.0)
    # the photo economy (issue 13 part 2, docs/benchmarks.md h-econ13): fly on past the target
    # for a larger pool of photos to prune back from, by a share of the time it took, which
    # keeps the mission time in proportion on every scene (a higher target_fraction lengthened
    # town's mission by 14-29 % over three sample seeds, castle's by 6-28 %)
    overshoot_time_fraction: float | None = Field(
        None, ge=0, description="once target_fraction is reached, the planning goes on until "
        "the longest vehicle's mission time is (1 + this) x what it was then (None: it stops "
        "at the target; planner.mission.outer_loop)")
    max_obs_per_point: int = Field(64, ge=2, description="views kept per surface point")
    # issue 15 (docs/benchmarks.md h-angle15): the dense stage measures a wall less completely
    # from views more grazing than about 60 deg (town 12+17: C @ 30 cm 91-96 % of the wall
    # samples whose second-best view is within 60 deg, 77-87 % for 60-70 deg)
    count_max_incidence_deg: float | None = Field(
        None, gt=0, le=90, description="a view counts towards a sample's h (eq. 5), so its "
        "coverage, the capture gain, the group rule, floors and pruning guards and the "
        "search's c, only when it sees the sample within this incidence (the planner's "
        "visibility, planner.recon.visibility.counted_cos_min); None: the camera's "
        "max_incidence_deg (85), the paper's rule. Photos, yardstick and reconstruction keep "
        "the camera's")
    # issue 15 (docs/benchmarks.md h-demo15, h-near15): the per-pair feature that ranks town
    # 12+17's Error 95 is the distance of a stereo pair's farther camera (ours 32-35 m from
    # its points, oblique's 26-29 m); lowering d_max would move h's w3 and the GSD thresholds
    count_max_distance_m: float | None = Field(
        None, gt=0, description="a view counts towards a sample's h (eq. 5), so its coverage, "
        "the capture gain, the group rule, floors and pruning guards and the search's c, only "
        "when it is within this distance of the sample (the planner's visibility, "
        "planner.recon.visibility.counted_range_m); None: the camera's d_max. h's distance "
        "term w3, photos, yardstick and reconstruction keep the camera's d_max")
    # surface groups (planner.recon.surface_groups, planner.mission.group_rule; not in the
    # paper): the stop test also asks every group of one building's surface facing one way to
    # be covered, so a small surface (demo's tower roof: 27 of 3189 samples) is not left unseen
    group_stop: bool = Field(
        False, description="the stop test also requires every surface group (building x "
        "orientation) of at least group_min_samples samples to reach target_fraction - "
        "group_coverage_slack, or be proven unreachable, or stall (planner.mission.group_rule)")
    group_min_samples: int = Field(
        20, ge=1, description="groups with fewer planner samples are reported, not required "
        "(20 samples: about 57 m^2 at the default 0.35 samples/m^2)")
    group_coverage_slack: float = Field(
        0.32, ge=0, lt=1.0, description="a group's target is target_fraction minus this "
        "(0.92 - 0.32 = 60 % of its samples at h' >= good_h: the rule is against holes, the "
        "global target does the rest; measured on demo, 80 % chased walls at 70-80 % for 49 % "
        "more mission time)")
    group_up_min_nz: float = Field(
        0.5, gt=0, lt=1.0, description="a sample whose normal's up component is above this "
        "(slope under 60 deg) is 'up' (roofs), below minus this 'down' (eaves), else a wall")
    group_wall_sectors: int = Field(
        4, ge=1, le=36, description="walls are split by the azimuth of their normal into this "
        "many equal sectors, the first centred on east (4: E, N, W, S)")
    group_reach_min_views: int = Field(
        2, ge=1, description="a sample is reachable when this many usable candidate viewpoints "
        "see it (distance, incidence, occlusion, image rectangle of some direction of the set); "
        "a group whose reachable share is below its target is reported unreachable")
    group_capture_min_gain: float = Field(
        0.05, ge=0, description="in a round of group tasks, a capture needs a marginal gain of "
        "this x c_ref instead of search.capture_min_gain: the first photo of an unseen 27-sample "
        "roof gains only k7 x 27 = 0.08 c_ref (no pair yet), under the usual 0.25, so it was "
        "never taken (pruning removes what turns out redundant)")
    group_service_s: float = Field(
        0.0, ge=0, description="assign_earliest (planner.mission.group_rule) counts this much "
        "time at each group task (the search near it and its views) before the vehicle's next "
        "group; 0: straight travel only, so a vehicle that finishes early can be given every "
        "group of a round (town, h-photo11: one vehicle's three groups set the max mission time)")
    group_stall_rounds: int = Field(
        2, ge=1, description="a group given tasks in this many consecutive rounds without its "
        "coverage rising is reported stalled and no longer required")


class RlmParams(_Model):
    """Reconstructability loss map and task localisation (paper 3.1.2, eq. 9)."""

    r0_m: float = Field(5.0, gt=0)
    r1_factor: float = Field(0.75, gt=0, description="r1 = r1_factor * d_max")
    n_tasks_small: int = Field(7, ge=1)
    n_tasks_large: int = Field(12, ge=1)
    # A scene whose footprint exceeds this area is "large" (paper: 12 tasks, d_ext 10, r_neib 7).
    large_scene_area_m2: float = Field(30000.0, gt=0)
    # Tall scenes (issue 13 part 3; not in the paper, whose loss map is horizontal): tasks get
    # heights from a loss map per height layer (planner.recon.tasks3d). The four older built-in
    # scenes
    # are not tall by this rule, so they plan as before.
    tall_aspect: float | None = Field(
        2.0, gt=0, description="a scene is tall when its buildings' height exceeds this x the "
        "smaller side of their footprint box (None: never, the paper's horizontal tasks only)")
    tall_height_factor: float = Field(
        1.5, gt=0, description="... or exceeds this x d_max (a tower among other buildings)")
    task_layer_m: float = Field(
        16.0, gt=0, description="height of a task layer on a tall scene (layers are made "
        "thinner so there are at least as many as vehicles)")
    task_height_offset_m: float = Field(
        4.0, ge=0, description="a layered task is this far above the loss-weighted mean height "
        "of its layer's unseen surface (the camera looks down: 20 deg at the flattest)")
    group_task_standoff_m: float = Field(
        12.0, gt=0, description="a surface group's task (planner.mission.group_rule) is this far "
        "from the centroid of its uncovered samples along their mean normal (a roof's: above "
        "it; a wall's: in front of it, task_height_offset_m higher)")
    group_pass_factor: float = Field(
        1.5, ge=0, le=4.0, description="a short group's task is the exit of a straight pass "
        "over its standoff point, this x group_task_standoff_m beyond it in the direction its "
        "vehicle comes from (a wall's: only along the wall), and counts reached within the "
        "standoff of that exit: 1.5 puts the zone's near edge 6 m past a roof's standoff "
        "point, so the vehicle flies over the roof (planner.mission.group_pass)")

    @model_validator(mode="before")
    @classmethod
    def _drop_retired(cls, data: Any) -> Any:
        """_RETIRED_RLM_KEYS out (older plan files and configs still load)."""
        if isinstance(data, dict) and any(k in data for k in _RETIRED_RLM_KEYS):
            log.info("rlm: %s no longer used (the ring of group tasks is a pass now); ignored",
                     ", ".join(k for k in _RETIRED_RLM_KEYS if k in data))
            data = {k: v for k, v in data.items() if k not in _RETIRED_RLM_KEYS}
        return data
