"""The viewpoint search and the planning loop around it (``SearchParams``: paper 3.3.2, 3.3.3,
Algorithm 1), with the stages after the search (refit, mid-segment captures, capture gain,
pruning, re-aiming) and the planning budgets.

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_deg`` degrees, ``_mps`` m/s,
``_mps2`` m/s^2, ``_dps`` degrees per second.
"""

from __future__ import annotations

from typing import Annotated

from pydantic import Field

from planner.params.base import _Model

__all__ = ["SearchParams"]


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
    # The planning budget is work, not time, so a seed gives the same plan at any load (another
    # CPU's numpy SIMD code may round the last bits apart):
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
    # the hop model (planner.search.hops; 2026-12-24, h-turn10, docs/benchmarks.md): "turn"
    # lets a hop end slower, so a turn towards a task behind is a slow-turn-accelerate, not a
    # wide loop; "cruise" is the former model (every hop ends at cruise along its chord)
    hop_model: str = Field(
        "turn", pattern="^(cruise|turn)$", description="'turn': hops may also end at the "
        "turn_speed_levels of the cruise speed; 'cruise': at cruise only (planner.search.hops)")
    turn_speed_levels: tuple[Annotated[float, Field(ge=0.0, lt=1.0)], ...] = Field(
        (0.5,), description="hop_model 'turn': the slower end speeds offered, as fractions "
        "of the cruise velocity along the hop's chord (0: at rest)")
    turn_offer_deg: float | None = Field(
        90.0, gt=0, le=180, description="hop_model 'turn': a target gets the slow ends when "
        "its cruise hop had to be stretched or the task is more than this off its chord "
        "(None: every target)")
    # off by default (docs/benchmarks.md, "Photos at matched coverage III", h-view13)
    roof_view_fraction: float | None = Field(
        None, gt=0, le=1.0, description="roof views (planner.search.roof_views): every "
        "expansion is also offered the roof_view_k candidates nearest the point above v_ext at "
        "the column's highest upward-facing sample + this * d_max; None: off")
    roof_view_k: int = Field(3, ge=1, le=32, description="roof views: extra neighbours offered")
    roof_normal_max_deg: float = Field(
        30.0, gt=0, lt=90, description="roof views: a sample faces up when its normal is "
        "within this of the vertical")
    # off by default (docs/benchmarks.md, "Photos at matched coverage VI", h-attract13)
    view_attractor_k: int | None = Field(
        None, ge=1, le=32, description="view attractors (planner.search.view_attractors): the "
        "TSP baseline's greedy view selection run once on the planner's samples to "
        "recon.target_fraction, and every expansion also offered this many of its not yet "
        "visited views nearest v_ext within view_attractor_radius_factor x r_neib; None: off")
    view_attractor_radius_factor: float = Field(
        1.0, gt=0, le=4.0, description="view attractors: offered within this x r_neib of v_ext")
    view_attractor_bonus: float = Field(
        0.0, ge=0, description="view attractors: added to the contribution c (in c_ref) of a "
        "neighbour at a not yet visited selected view, in the score's W2 and W3 only")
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
    # 1 by default since 2026-12-25: the plan is the same either way (tested; byte-identical on
    # castle, town and school). 2 was the default from h-plan9 (the calling thread's CPU, the
    # critical path on an idle 2-core machine, 0.66-0.86x then); once the search's kernels were
    # compiled, the worker's extra work (the contributions of neighbours whose moves turn out
    # unsafe) and the two threads' GIL hand-overs cost more than it saves: idle, fresh
    # processes, 1 against 2 threads, wall 0.77x castle, 0.87x town, 0.93x school, CPU
    # 0.67-0.80x (docs/benchmarks.md, "Planning time VI: one search thread")
    gain_threads: int = Field(
        1, ge=1, le=2, description="2: the neighbours' contributions of an expansion are "
        "computed in a worker thread while the search checks the moves to them, and shared "
        "with the calling thread once it is done (planner.search.gain_ahead; the same plan, "
        "tested); 1: all in the calling thread")
    # h-speed13 (docs/benchmarks.md, "Planning time VII"): the worker given only what the
    # serial search computes (the safe neighbours' contributions), and the calling thread
    # taking from the same batch; off by default until measured on an idle machine
    gain_when: str = Field(
        "ahead", pattern="^(ahead|after_check)$", description="with gain_threads 2, when the "
        "worker gets an expansion's contributions (planner.search.gain_ahead): 'ahead', every "
        "neighbour's while the calling thread checks the moves; 'after_check', only the safe "
        "ones' once the check is done, the calling thread computing beside it (no work for "
        "unsafe neighbours; the same plan either way)")
    gain_switch_interval_s: float | None = Field(
        5e-4, gt=0, le=0.1, description="while the worker thread of gain_threads 2 lives, the "
        "interpreter's thread switch interval (sys.setswitchinterval; Python's own default "
        "5 ms), restored when it ends (planner.search.gain_ahead): a thread waiting for the "
        "GIL gets it sooner, so the worker starts a batch while the calling thread checks the "
        "moves (scheduling only: the plan is the same); None: left as it is")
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
        "floor", pattern="^(floor|coverage|coverage_split)$",
        description="what the pruning keeps: 'floor', every planner sample's h' at "
        "min(h' before, prune_keep_h) - prune_slack_h; "
        "'coverage', only the number of planner samples at h' >= good_h (the metric itself), "
        "removing first the photos that uncover the fewest; 'coverage_split', the same chosen "
        "on one half of the planner's samples and stopped by the other half "
        "(planner.mission.prune_captures)")
    # off by default: measured (docs/benchmarks.md, h-photo13) on the default plans it removes
    # 10 / 0 / 0.7 % of castle's / town's / school's photos (the guard half starts near the
    # target) and castle's held-out h' >= 12 falls 0.06 point under TSP's; with group_stop (and
    # group_service_s 60) castle / town / school take 1.02 / 1.08 / 1.00x TSP's photos at
    # matched held-out coverage, but town's time is then 0.86x TSP's
    prune_split_pass: bool = Field(
        False, description="after the pruning pass, a second one with prune_objective "
        "'coverage_split' (planner.mission.prune_captures)")
    prune_split_target: float | None = Field(
        None, gt=0, le=1.0, description="the share of the guard half at h' >= good_h the split "
        "pass keeps (None: recon.target_fraction): with a mission flown to a higher "
        "target_fraction, the photos pruned back down to this one")
    # off by default (issue 13 part 2, docs/benchmarks.md "Photos at matched coverage VII",
    # h-photo13): the search and the re-aiming chose the photos on the planner's samples, so a
    # pruning pass read on them again keeps less held-out coverage than it counts (castle's
    # photo-economy plan: 92.75 % of them, 91.4 % held out); read on a set of its own the pass
    # overfits less
    prune_fresh_density_per_m2: float | None = Field(
        None, gt=0, description="the pruning passes (and the exchanges) read h' on surface "
        "samples of their own, drawn at this density with seed sampling.seed + "
        "prune_fresh_seed_offset, not on the planner's samples (planner.mission."
        "prune_samples); None: on the planner's samples")
    prune_fresh_seed_offset: int = Field(
        7_919, ge=1, description="the pruning's own samples are drawn with seed sampling.seed "
        "+ this (an error when that is the held-out yardstick's seed, planner.yardstick."
        "holdout)")
    # off by default (issue 13 part 2 with issue 15's limit, docs/benchmarks.md "Photos at
    # matched coverage IX", h-yard60): under recon.count_max_incidence_deg 60 the pruning's
    # guards count fewer views than the yardstick, so they keep photos its held-out h' does not
    # need (castle, the search's 1074 photos: 718 at 91.7 % held out pruned on the 60-deg count,
    # 665 at 91.6 % on the camera's 85 deg, 2 samples per m^2)
    prune_count_max_incidence_deg: float | None = Field(
        None, gt=0, le=90, description="the pruning passes (and the exchanges) count a view "
        "towards a sample's h only within this incidence (planner.mission.prune_samples; 85, "
        "the camera's, counts as the yardstick does); None: as the planner's visibility, "
        "recon.count_max_incidence_deg. On the planner's samples a second visibility is "
        "built for them (its own ray casts)")
    prune_split_objective: str = Field(
        "coverage_split", pattern="^(coverage_split|coverage)$",
        description="the split pass's objective: 'coverage_split' (chosen on one half, stopped "
        "by the other) or 'coverage' (chosen and stopped on every sample: with "
        "prune_fresh_density_per_m2 samples nothing else chose on)")
    prune_swap_pass: bool = Field(
        False, description="after the split pass, exchanges over the photos it started from: "
        "one put back, two or more kept ones out, chosen on the choose half, stopped by the "
        "guard half (planner.mission.swap_captures)")
    swap_margin: float = Field(
        0.01, ge=0, le=0.2, description="the exchange pass runs on the split pass's photos "
        "pruned to this much above its target (at the target the guard half has no room for "
        "an exchange), then the split pass prunes to the target")
    swap_rounds: int = Field(
        2, ge=1, description="the exchange pass's sweeps over the split pass's removed photos "
        "at most")
    # re-aiming after planning (planner.mission.reaim_captures): off by default. Measured
    # (docs/benchmarks.md, Part 2, "Re-aiming the camera" and "Re-aiming made cheaper"): castle
    # 1.29x -> 1.23x TSP's photos, town 1.28x -> 1.14x, school 1.23x -> 1.21x, for 16-48 s more
    # planning CPU (60-80 % of the planning's own); time and energy unchanged
    reaim_captures: bool = Field(
        False, description="after planning and before the pruning, choose the photos again "
        "along the flown trajectories: greedy over (time x gimbal pitch) on the planner's "
        "samples, trajectories unchanged (planner.mission.reaim_captures)")
    reaim_keep_smaller: bool = Field(
        True, description="re-aiming: both the planned and the re-aimed photos go through "
        "the pruning passes and the re-aimed are kept only when they end no more (on school "
        "the re-aiming took 2003 photos against the search's 1931, 1826 against 1725 after "
        "the pruning, docs/benchmarks.md h-photo13); False: the re-aimed, whatever their number")
    reaim_stop_fraction: float | None = Field(
        None, gt=0, le=1.0, description="re-aiming: the gains counted on the split pass's "
        "choose half only, and the greedy stopped once the guard half's share at h' >= "
        "good_h reaches this (None: once the selection holds the planned photos' share and "
        "sum of min(h', keep_h))")
    reaim_dt_s: float = Field(
        1.0, gt=0, description="re-aiming: time step of the candidate photos along each "
        "trajectory (the planned photo times are candidates too)")
    reaim_pitch_step_deg: float = Field(
        10.0, gt=0, le=90, description="re-aiming: gimbal pitch step of the candidates over "
        "the gimbal's range (CameraParams.gimbal_pitch_min_deg .. max), plus pitch_set_deg")
    # per surface group floors of the photo passes (issue 15, h-wall15): off by default. The
    # preset's re-aiming and pruning kept the plan's share of samples but let one wall go
    # (town building 12's east wall at 83.6 % of the planner's samples at h' >= 12, 62 % of
    # its true samples within 30 cm after reconstruction, docs/benchmarks.md h-town15). Measured
    # at 0.9 with the preset and group_stop (docs/benchmarks.md "Town 12+17: the east wall",
    # h-wall15): the wall back to 95 % of its planner samples but 66 % within 30 cm, another wall
    # down, C @ 30 cm 94.6 % against 95.6 %; with reaim_pitch_set_only 76 % and 94.2 %: neither
    # is in the preset
    prune_group_floor: float | None = Field(
        None, gt=0, le=1.0, description="re-aiming and pruning keep every surface group "
        "(planner.recon.surface_groups, building x orientation, of at least "
        "recon.group_min_samples samples) at min(its share at h' >= good_h before the pass, "
        "this): the re-aiming goes on until every group is there, a pruning removal that "
        "would take one below it is refused (None: no per-group floor)")
    reaim_pitch_set_only: bool = Field(
        False, description="re-aiming: the candidates' gimbal pitches are the camera's "
        "pitch_set_deg only (the search's own pitches), not the grid of reaim_pitch_step_deg: "
        "photos of a wall at like pitches, for like-pitch stereo pairs")
    prune_min_overlap: float = Field(
        0.3, gt=0, le=1.0, description="two photos are match partners when each shares this "
        "fraction of its visible samples with the other")
    prune_min_partners: int = Field(
        2, ge=0, description="every remaining photo keeps min(this, its partners before) "
        "match partners")
    # stereo match partners (issue 15, h-e95; planner.mission.stereo_partners): off by default;
    # measured on town 12+17 with the incidence limit 60: Error 95 35.3 -> 36.2 cm, more photos
    prune_stereo_partners: bool = Field(
        False, description="match partners must also be a stereo pair the dense stage measures "
        "precisely: axes within prune_stereo_max_axis_deg, baseline / depth within "
        "prune_stereo_base_depth (planner.mission.stereo_partners)")
    prune_stereo_max_axis_deg: float = Field(
        5.0, gt=0, le=90, description="stereo partners: largest angle between optical axes")
    prune_stereo_base_depth: tuple[float, float] = Field(
        (0.04, 0.35), description="stereo partners: baseline / median depth bounds (the "
        "dense stage's min / max_base_depth_ratio)")
    # flights cut after the pruning (issue 13 part 2, h-short13; planner.mission.flight_cuts):
    # off by default (the plans are the search's trajectories); measured in docs/benchmarks.md
    # "Photos at matched coverage VIII"
    cut_flights: bool = Field(
        False, description="after the re-aiming and pruning, replace runs of trajectory knots "
        "between kept captures by single quintics where that is shorter, within the refit's "
        "limits and the search's safety test (planner.mission.flight_cuts)")
    cut_time_grow: float = Field(
        1.05, gt=1.0, le=2.0, description="flight cuts: the grid factor of a cut's duration, "
        "from the straight line at the speed limit up")
    cut_rounds: int = Field(
        2, ge=1, le=5, description="flight cuts: rounds over the vehicles (from the second, "
        "each decided again against the others' cut flights, kept when shorter)")
    cut_min_saving_s: float = Field(
        0.2, ge=0, description="flight cuts: a cut saves at least this much flight time")
    cut_price_time: bool = Field(
        False, description="flight cuts: a cut's duration minimises J + rho T on its grid "
        "(rho = time_price_jref_per_s J_ref, the refit's price_time rule) instead of being the "
        "shortest within the limits, at most time_price_max_stretch x the shortest and still "
        "saving cut_min_saving_s (h-cut13b)")
    refit_speed_fraction: float = Field(
        0.8, gt=0.1, le=1.0, description="speed limits of the refit's time allocation / limits")
    # ablations of the paper's Figure 10 (bench/bench_plan.py); the defaults are the method
    task_mode: str = Field(
        "rlm", pattern="^(rlm|uniform)$", description="tasks from the loss map or a uniform grid")
    allocation_mode: str = Field(
        "pso", pattern="^(pso|random)$", description="PSO task sequences or random ones")
