"""The planner's parameters, tolerances and limits, and those every layer shares, documented.

The models are pydantic (validated, immutable) so that a wrong value in a config file gives an
error that names the field. Defaults follow Sui et al., Drones 2023, section 4.2.3, where the paper
gives a value; where it does not, the choice is written next to the field.

The limits a plan and a flight keep (vehicle kinematics, separation and clearance, scene size,
battery) are in planner.limits (imported here, so ``planner.params`` still names them all);
fleet-only models (flight execution, the simulated vehicles) are in fleet.params, named presets
in planner.presets.

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_deg`` degrees, ``_mps`` m/s,
``_mps2`` m/s^2, ``_dps`` degrees per second.
"""

from __future__ import annotations

import math

from pydantic import BaseModel, ConfigDict, Field, model_validator

from planner.limits import BatteryParams, SafetyParams, SceneLimits, VehicleLimits

__all__ = ["AllocationParams", "BatteryParams", "CameraParams", "GeoOrigin", "PlannerParams",
           "ReconParams", "ReplanParams", "RlmParams", "SafetyParams", "SamplingParams",
           "SceneLimits", "SearchParams", "VehicleLimits"]


class _Model(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")


class GeoOrigin(_Model):
    """Geodetic position of the scene's ENU (0, 0, 0). Default: PX4 SITL's default home."""

    lat: float = Field(47.397742, ge=-90.0, le=90.0)
    lon: float = Field(8.545594, ge=-180.0, le=180.0)
    alt: float = Field(489.4, ge=-500.0, le=9000.0, description="metres above the WGS84 ellipsoid")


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
    max_obs_per_point: int = Field(64, ge=2, description="views kept per surface point")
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
    group_stall_rounds: int = Field(
        2, ge=1, description="a group given tasks in this many consecutive rounds without its "
        "coverage rising is reported stalled and no longer required")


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
    group_task_points: int = Field(
        3, ge=1, le=12, description="a short group gets this many tasks, on a ring across its "
        "mean normal, all for one vehicle in a row: each search sees the previous one's "
        "photos, so it chooses the pairs' second photos (h' needs pairs with parallax)")
    group_task_ring_factor: float = Field(
        0.5, ge=0, le=2.0, description="radius of that ring / group_task_standoff_m (0.5: 6 m "
        "at 12 m, 28 deg of parallax between opposite points)")


class AllocationParams(_Model):
    """Task allocation by particle swarm (paper 3.2, eq. 10)."""

    k4: float = 0.2
    k5: float = 0.8
    k6: float = 0.1
    n_particles: int = Field(40, ge=2)
    iterations: int = Field(150, ge=1)
    stall_iterations: int | None = Field(
        None, ge=1, description="stop the PSO once its best cost has not improved (by more "
        "than planner.alloc.allocation.STALL_FTOL of itself) for this many iterations in a row "
        "(pyswarms' ftol / ftol_iter); None: always ``iterations``")
    c1: float = 0.5
    c2: float = 0.3
    w: float = 0.9
    every_vehicle_busy: bool | None = Field(
        None, description="no vehicle left without a task after the PSO when there are enough "
        "(planner.alloc.allocation.every_vehicle_busy; None: on tall scenes only, False: never)")


class SearchParams(_Model):
    """Hybrid-A* path search (paper 3.3.2, 3.3.3, Algorithm 1)."""

    # d_ext = 2 r_neib (paper: 7 / 5 small, 10 / 7 large): longer, straighter hops are faster and
    # cheaper in jerk; the mid-segment captures fill in between the viewpoints
    # (docs/design-choices.md, docs/benchmarks.md)
    d_ext_small_m: float = Field(10.0, gt=0)
    r_neib_small_m: float = Field(5.0, gt=0)
    d_ext_large_m: float = Field(14.0, gt=0)
    r_neib_large_m: float = Field(7.0, gt=0)
    d_end_m: float = Field(30.0, gt=0)
    b1: float = 9.0
    b2: float = 15.0
    b3: float = 1.0
    max_expansions: int = Field(400, ge=1, description="per search towards one task")
    # 60 (was 6): a round on a large scene adds only ~70 views; the paper ends on coverage or
    # energy, so this is a safety bound (planner-search, helper C)
    max_rounds: int = Field(60, ge=1, description="outer loop rounds (RLM, tasks, allocation)")
    # The planning budget is work, not time, so a seed gives the same plan on any machine:
    # school reaches its coverage target in about 3300 expansions (298 searches, 27 rounds);
    # 6000 is roughly what the former 110 s wall-time budget allowed on an idle 2-core machine.
    max_expansions_total: int | None = Field(
        6000, ge=1, description="planning work budget: search expansions over the whole "
        "planning run (checked before each search; None: no limit but max_rounds)")
    workers: int = Field(
        1, ge=1, le=64, description="threads for the visibility ray casts of large batches "
        "(planner.recon.visibility; at least 16 positions per thread): the plan is the same "
        "for any number (tested); 1 (default) computes in the calling thread. Measured on the "
        "2-core machine under load: batches of a search (about 8 positions) were slower in "
        "threads, so only large batches (the c_ref sample) are split")
    max_wall_s: float | None = Field(
        None, gt=0, description="optional planning wall-time cap (None: off). A cap makes the "
        "result depend on machine load; a plan it cuts short is marked incomplete")
    # The paper's budget "65" has unknown units; ours is the sum over vehicles of the normalised
    # jerk energy J / J_ref (see planner.traj.trajectory), a dimensionless figure.
    energy_budget: float = Field(65.0, gt=0)
    # planner-search (helper C) additions; see planner.search.hybrid_astar and
    # planner.mission.outer_loop.
    cruise_fraction: float = Field(
        0.8, gt=0.1, le=1.0, description="pass-through speed at viewpoints / speed limits")
    yaw_rate_fraction: float = Field(
        0.5, gt=0.05, le=1.0, description="yaw change allowed between captures / (rate * dt)")
    neighbours_k: int = Field(10, ge=1, le=64, description="k of the k-NN around v_ext")
    # 2 m (2026-12-24, h-plantime8, docs/benchmarks.md): the same plans on castle, town and
    # school (byte-identical on castle and town); the checks replayed 0.87x, 2-3 % of a plan
    safe_check_coarse_spacing_m: float | None = Field(
        2.0, gt=0, description="safe-move checks first sample each segment this far apart at "
        "its own speed bound and accept it only where the fine 0.5 m test provably would; the "
        "others get the fine test (planner.search.safety: the fine test's decisions where the "
        "clearance is 1-Lipschitz; None: the fine test only)")
    level_tangent: bool = Field(
        True, description="v_ext along the horizontal part of the end tangent "
        "(planner.search.hybrid_astar)")
    neighbour_z_scale: float = Field(
        1.2, ge=1.0, le=10.0, description="vertical distances count this many times in the "
        "k-NN around v_ext (1: the paper's Euclidean ball; see planner.search.hybrid_astar)")
    min_views_per_task: int = Field(3, ge=1, description="viewpoints before a task counts reached")
    no_progress_rounds: int = Field(
        2, ge=1, description="consecutive rounds without progress that end the planning")
    stuck_wait_s: float = Field(
        10.0, gt=0, description="a vehicle with no safe extension hovers this long (if safe) "
        "before its next search, so that others can move away")
    balance_slack_s: float | None = Field(
        60.0, gt=0, description="a vehicle this far ahead of the earliest other skips the rest "
        "of its round's tasks (planner.mission.outer_loop; None: never)")
    # None: on tall scenes only (planner.recon.tasks3d): measured on the flat ones it cost CPU,
    # photos and time (castle 2026-12-24: 17.8 -> 21.9 s CPU, 870 -> 892 photos, 1149 -> 1273 s,
    # 139 -> 151 Wh; planner.mission.balance)
    work_stealing: bool | None = Field(
        None, description="a vehicle whose round's tasks are used up takes a queued task of "
        "one whose plan ends later (planner.mission.balance; None: on tall scenes only, "
        "False: never)")
    steal_lag_s: float | None = Field(
        None, ge=0, description="with work_stealing None, on flat scenes: a vehicle steals only "
        "from one whose plan ends at least this long after its own (planner.mission.balance."
        "steal_rule; None: no stealing on flat scenes; tall scenes and work_stealing True "
        "steal whenever the thief's plan ends earlier)")
    steal_unallocated: bool = Field(
        False, description="with work_stealing None, on flat scenes: a vehicle the round's "
        "allocation gave no task steals (planner.mission.balance.steal_rule; with steal_lag_s "
        "only behind that lag)")
    mission_time_budget_s: float | None = Field(
        None, gt=0, description="stop adding rounds once a vehicle's mission passes this")
    c_ref_samples: int = Field(120, ge=1, description="candidates sampled for c normalisation")
    w1_norm_factor: float = Field(
        3.0, gt=0, description="W1 energy scale: J_norm = 720 (factor * d_end)^2 "
        "(planner.search.hybrid_astar)")
    refit: bool = Field(
        True, description="replace each search's path by the minimum-jerk spline through it")
    smooth_iterations: int = Field(
        0, ge=0, le=50, description="smoothing passes over a refit's knots (planner.traj.refit)")
    smooth_max_shift_m: float = Field(
        3.0, ge=0, description="a smoothed knot (capture) stays this close to its lattice point")
    time_price_jref_per_s: float = Field(
        0.02, ge=0, description="refit re-timing: energy (J_ref) one second of flight is worth "
        "(planner.traj.refit.price_time; 0: as fast as the limits allow)")
    time_price_max_stretch: float = Field(
        3.0, ge=1.0, description="re-timing stretches a segment to at most this x its time")
    mid_captures: bool = Field(
        True, description="also capture inside refit segments (planner.traj.refit.mid_captures)")
    min_capture_interval_s: float = Field(
        2.0, gt=0, description="shortest time between two captures of one vehicle (camera)")
    mid_capture_min_c: float = Field(
        0.25, ge=0, description="a mid-segment capture needs c >= this * c_ref")
    capture_gain_cap_h: float | None = Field(
        14.0, gt=0, description="capture-gain rule (planner.recon.capture_gain): h' above which a "
        "point gains nothing from another photo; None: every offered capture is taken")
    capture_min_gain: float = Field(
        0.25, ge=0, description="a capture (viewpoint or mid-segment) needs a marginal gain "
        ">= this * c_ref (planner.recon.capture_gain)")
    gain_stride: int = Field(
        1, ge=1, le=16, description="the search's marginal gains (search_by_gain) estimated on "
        "every gain_stride-th surface point, each counted gain_stride times "
        "(planner.recon.strided_query; commits, photos' gains, the stop test and the pruning "
        "use every point); 1: every point, the exact query")
    search_by_gain: bool = Field(
        True, description="the search scores viewpoints by their marginal gain "
        "(planner.recon.capture_gain, with capture_gain_cap_h) instead of eq. 15's c (False)")
    # off by default: measured (docs/benchmarks.md, Part 2 and "Reconstruction quality") it
    # saves photos at equal coverage (castle 1.18x -> 1.12x TSP's at 1.5) but costs mission time
    # (castle +9 % at 1.5, +28 % at 1.0) and held-out coverage (demo h' >= 12: 92.8 -> 91.9 %
    # at 1.5). Since the dense stage's framing fix it makes demo building 1's reconstruction
    # more complete (C @ 30 cm 78.8 -> 85.1 %) with a lower Error 95 (43.4 -> 36.6 cm); the
    # older figures (75.1 -> 57.8 %) predate that fix (docs/benchmarks.md, reconstruction)
    capture_gain_gsd_factor: float | None = Field(
        None, gt=0, description="GSD limit of the marginal gain (planner.recon.capture_gain): a "
        "point counts only when d / cos(incidence) <= this * d_max (resolved at the target GSD); "
        "None: every visible point counts (the default)")
    # post-planning pruning of redundant photos (planner.mission.prune_captures)
    prune_captures: bool = Field(
        True, description="after planning, remove the photos whose removal keeps every "
        "planner sample's h' at min(h' before, prune_keep_h) (planner.mission.prune_captures)")
    prune_keep_h: float | None = Field(
        None, gt=0, description="h' level the pruning keeps (None: capture_gain_cap_h, or "
        "recon.good_h when that is None)")
    # 1.0: measured on castle / town / school (docs/benchmarks.md, Part 2): 0 removes only 3-5 %
    # of the photos (nearly every photo pairs with some point just above good_h), 1.5-2 cost
    # more held-out coverage at h' >= 12 than the photos saved
    prune_slack_h: float = Field(
        1.0, ge=0, description="h' a point may lose below min(h' before, prune_keep_h)")
    prune_protect_h: float | None = Field(
        None, gt=0, description="points whose h' is below this before pruning are not "
        "protected (None: every point is)")
    # "coverage" (issue 13 part 2, candidate (a)): measured on castle it keeps no more held-out
    # coverage per photo than "floor" (docs/benchmarks.md, Part 2), so "floor" stays the default
    prune_objective: str = Field(
        "floor", pattern="^(floor|coverage)$", description="what the pruning keeps: 'floor', "
        "every planner sample's h' at min(h' before, prune_keep_h) - prune_slack_h; "
        "'coverage', only the number of planner samples at h' >= good_h (the metric itself), "
        "removing first the photos that uncover the fewest")
    # re-aiming after planning (planner.mission.reaim_captures): off by default. Measured
    # (docs/benchmarks.md, Part 2, "Re-aiming the camera" and "Re-aiming made cheaper"): castle
    # 1.29x -> 1.23x TSP's photos, town 1.28x -> 1.14x, school 1.23x -> 1.21x, for 16-48 s more
    # planning CPU (60-80 % of the planning's own); time and energy unchanged
    reaim_captures: bool = Field(
        False, description="after planning and before the pruning, choose the photos again "
        "along the flown trajectories: greedy over (time x gimbal pitch) on the planner's "
        "samples, trajectories unchanged (planner.mission.reaim_captures)")
    reaim_dt_s: float = Field(
        1.0, gt=0, description="re-aiming: time step of the candidate photos along each "
        "trajectory (the planned photo times are candidates too)")
    reaim_pitch_step_deg: float = Field(
        10.0, gt=0, le=90, description="re-aiming: gimbal pitch step of the candidates over "
        "the gimbal's range (CameraParams.gimbal_pitch_min_deg .. max), plus pitch_set_deg")
    prune_min_overlap: float = Field(
        0.3, gt=0, le=1.0, description="two photos are match partners when each shares this "
        "fraction of its visible samples with the other")
    prune_min_partners: int = Field(
        2, ge=0, description="every remaining photo keeps min(this, its partners before) "
        "match partners")
    refit_speed_fraction: float = Field(
        0.8, gt=0.1, le=1.0, description="speed limits of the refit's time allocation / limits")
    # ablations of the paper's Figure 10 (bench/bench_plan.py); the defaults are the method
    task_mode: str = Field(
        "rlm", pattern="^(rlm|uniform)$", description="tasks from the loss map or a uniform grid")
    allocation_mode: str = Field(
        "pso", pattern="^(pso|random)$", description="PSO task sequences or random ones")


class PlannerParams(_Model):
    """Everything the planner uses. Written into every plan file (``params``)."""

    camera: CameraParams = CameraParams()
    recon: ReconParams = ReconParams()
    sampling: SamplingParams = SamplingParams()
    rlm: RlmParams = RlmParams()
    allocation: AllocationParams = AllocationParams()
    search: SearchParams = SearchParams()
    limits: VehicleLimits = VehicleLimits()
    safety: SafetyParams = SafetyParams()
    scene_limits: SceneLimits = SceneLimits()
    battery: BatteryParams = BatteryParams()
    seed: int = 0


class ReplanParams(_Model):
    """Re-planning the remaining vehicles when one drops out (planner.mission.replan).

    Each remaining vehicle keeps its own planned path from the splice time up to its last own
    capture (cut ``keep_brake_margin_s`` before it would come within the planned separation of
    the dropped vehicle's keep-out column), then a C2 bridge and new searches (RLM tasks from
    the coverage still missing, PSO allocation among the remaining vehicles) until the full
    plan's coverage is reached again or a budget ends, then the return legs. The work budget
    (``max_expansions_total``) is small so that the re-plan is ready within the splice lead; a
    re-plan stopped by it is refined by a second one with ``refine_max_expansions_total``
    (fleet.mission.refine).
    """

    max_rounds: int = Field(4, ge=1, description="RLM / allocation rounds of the re-plan")
    max_expansions_total: int = Field(
        60, ge=1, description="search expansions over the whole re-plan (its work budget, no "
        "search beyond it): sized so that a school re-plan takes about 3 s CPU, within the 4 s "
        "splice lead on an idle machine (docs/benchmarks.md); the refinement does the rest")
    refine_max_expansions_total: int | None = Field(
        1500, ge=1, description="the work budget of the refinement that follows a re-plan "
        "stopped by its budget (fleet.mission.refine; FlightTolerances.replan_refine_lead_s "
        "ahead); None: no refinement")
    max_added_time_s: float = Field(
        600.0, gt=0, description="a vehicle planned this far past the old mission end gets no "
        "more searches")
    keep_brake_margin_s: float = Field(
        3.0, ge=0, description="own path kept until this long before a keep-out conflict")
    keepout_top_margin_m: float = Field(
        2.0, ge=0, description="the dropped vehicle's column reaches this far above its last "
        "known altitude (Hold altitude error)")
    search_max_expansions: int | None = Field(
        200, ge=1, description="expansions per search of the re-plan (None: the plan's "
        "search.max_expansions); around a keep-out a search needs more room than in the plan")
    coverage_without: bool = Field(
        False, description="also report the coverage without the re-plan (captures taken plus "
        "the remaining vehicles' own plans): one more commit of their captures, seconds on a "
        "large plan")
    coverage_done: bool = Field(
        False, description="also report the coverage of the captures taken alone: one more "
        "commit of them (the start state of the re-plan holds them with the kept captures)")
    leave_tries: int = Field(
        12, ge=1, description="knots of the kept path tried (latest first) for the bridge off "
        "it; the splice itself last")
    bridge_times_s: tuple[float, ...] = Field(
        (1.0, 1.6, 2.5), description="durations tried for the C2 bridge out of the kept path")
