"""The yardstick (issue 13): energy model, held-out samples, one timing rule, the oblique
survey's altitude, the paper preset."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scene_helpers import box_scene

from planner.baselines import ObliqueParams, clear_line_z, roof_level_m, survey_altitude_m
from planner.energy import G_MPS2, EnergyParams, power_terms, power_w, trajectory_energy_wh
from planner.params import PlannerParams, SamplingParams, VehicleLimits
from planner.presets import PRESETS, with_preset
from planner.scene import sample_surface
from planner.traj import (
    PiecewiseQuintic,
    RetimeParams,
    energy_at_time,
    hold,
    min_jerk_through,
    retime_trajectory,
)
from planner.yardstick import HoldoutParams, holdout_samples

# ----------------------------------------------------------------------------- energy


def _hover_by_hand(p: EnergyParams) -> float:
    w = p.mass_kg * G_MPS2
    area = p.n_rotors * math.pi * p.rotor_radius_m**2
    vh = math.sqrt(w / (2 * p.air_density_kgpm3 * area))
    p0 = p.profile_drag_coeff / 8 * p.air_density_kgpm3 * p.solidity * area * p.tip_speed_mps**3
    return (p.induced_factor * w * vh + p0) / p.efficiency + p.avionics_w


def test_hover_power_at_rest_is_the_closed_form_and_matches_the_p4_rtk_endurance():
    p = EnergyParams()
    hover = float(power_w(np.zeros((1, 3)), np.zeros((1, 3)), p)[0])
    assert hover == pytest.approx(_hover_by_hand(p), rel=1e-9)
    assert hover == pytest.approx(p.hover_power_w(), rel=1e-12)
    # 89.2 Wh at hover: DJI gives "about 30 min" of flight
    assert 25.0 < p.battery_wh / hover * 60 < 40.0
    other = EnergyParams(mass_kg=2.0, avionics_w=0.0)
    assert float(power_w([[0, 0, 0]], [[0, 0, 0]], other)[0]) == pytest.approx(
        _hover_by_hand(other), rel=1e-9)


def test_power_rises_with_climb_and_acceleration_and_falls_in_descent():
    z = np.zeros(3)
    hover = float(power_w([z], [z])[0])
    climbs = power_w([[0, 0, 0.5], [0, 0, 1.0], [0, 0, 2.0], [0, 0, 3.0]], np.zeros((4, 3)))
    assert np.all(np.diff(climbs) > 0) and climbs[0] > hover
    assert float(power_w([[0, 0, -1.0]], [z])[0]) < hover
    assert float(power_w([z], [[2.0, 0, 0]])[0]) > hover  # tilting to accelerate
    assert float(power_w([z], [[0, 0, 1.0]])[0]) > hover  # accelerating upward
    # the classic curve: forward flight first saves induced power, then parasitic power wins
    fwd = power_w([[v, 0, 0] for v in (0, 5, 10, 20)], np.zeros((4, 3)))
    assert fwd[1] < fwd[0] and fwd[3] > fwd[2]
    t = power_terms([[20.0, 0, 0]], [z])
    assert float(t.parasitic_w[0]) == pytest.approx(0.5 * 1.225 * 0.02 * 20.0**3)


def test_a_known_trajectory_integrates_to_the_hand_computed_wh():
    p = EnergyParams()
    tr = hold((1.0, 2.0, 30.0), 0.3, 600.0)
    assert trajectory_energy_wh(tr, p) == pytest.approx(_hover_by_hand(p) * 600.0 / 3600.0,
                                                        rel=1e-9)
    # a constant-velocity climb at 1 m/s for 100 s then a 200 s hover: the two powers by hand
    c = np.zeros((2, 4, 6))
    c[0, 2, :2] = (10.0, 1.0)
    c[1, 2, 0] = 110.0
    two = PiecewiseQuintic([0.0, 100.0], [100.0, 200.0], c)
    climb = float(power_w([[0, 0, 1.0]], [[0, 0, 0]], p)[0])
    want = (climb * 100.0 + _hover_by_hand(p) * 200.0) / 3600.0
    assert trajectory_energy_wh(two, p, dt_s=0.05) == pytest.approx(want, rel=1e-3)
    # climb power by hand (momentum theory, axial climb at Vc = 1 m/s): thrust = weight + drag,
    # v_i = -Vc/2 + sqrt((Vc/2)^2 + vh^2), profile ~ thrust^1.5, work = weight Vc
    w = p.mass_kg * G_MPS2
    drag = 0.5 * p.air_density_kgpm3 * p.drag_area_m2
    thrust = w + drag
    vh2 = thrust / (2 * p.air_density_kgpm3 * p.disc_area_m2)
    vi = -0.5 + math.sqrt(0.25 + vh2)
    mech = (p.induced_factor * thrust * vi + p.hover_profile_w * (thrust / w) ** 1.5 + drag
            + w * 1.0)
    by_hand = mech / p.efficiency + p.avionics_w
    assert climb == pytest.approx(by_hand, rel=1e-6)


# ----------------------------------------------------------------------------- held-out samples


def test_holdout_samples_are_dense_fresh_and_independent_of_the_plan_seed():
    scene = box_scene(30.0)
    hp = HoldoutParams()
    a = holdout_samples(scene, hp)
    planner = sample_surface(scene, SamplingParams())  # 0.35 per m^2, the planner's seed
    # same surface rules, 1 / 0.35 the density (expected counts; hidden faces dropped alike)
    assert len(a) / len(planner) == pytest.approx(1.0 / 0.35, rel=0.08)
    # visible building area (4 walls + roof) and nearby ground: >= 1 sample per m^2 of building
    n_bld = int(np.count_nonzero(~a.is_ground))
    assert n_bld >= 0.95 * (4 * 10 * 10 + 10 * 10)
    # fresh: none of the planner's points is a held-out point
    d = np.min(np.linalg.norm(a.points[:, None, :] - planner.points[None, ::7, :], axis=2))
    assert d > 1e-6
    # the held-out set does not follow the planning seed; another held-out seed changes it
    again = holdout_samples(scene, hp)
    assert np.array_equal(a.points, again.points)
    other = holdout_samples(scene, HoldoutParams(seed=hp.seed + 1))
    assert not np.array_equal(a.points[:10], other.points[:10])
    with pytest.raises(ValueError):
        HoldoutParams(density_per_m2=0.5)


# ----------------------------------------------------------------------------- timing rule


def _scaled(tr: PiecewiseQuintic, s: float) -> PiecewiseQuintic:
    """The same path flown s times slower (uniform time scaling)."""
    c = np.asarray(tr.coeffs) / s ** np.arange(6)
    return PiecewiseQuintic(np.asarray(tr.t0_s) * s, np.asarray(tr.T_s) * s, c)


def test_the_same_geometric_path_gets_the_same_j_for_any_original_timing():
    pts = np.array([[0, 0, 20], [15, 0, 20], [25, 10, 22], [25, 30, 22], [5, 35, 20.0]])
    lim = VehicleLimits()
    fast = min_jerk_through(pts, None, None, None, (0, 0, 0), (0, 0, 0), lim)
    knots = np.concatenate([[0.0], np.cumsum(np.asarray(fast.T_s) * [1.0, 2.5, 1.2, 3.0])])
    slow = min_jerk_through(pts, knots)
    assert fast.jerk_energy() > 2 * slow.jerk_energy()  # the timings really differ
    ja = retime_trajectory(fast, lim).jerk_energy()
    jb = retime_trajectory(slow, lim).jerk_energy()
    jc = retime_trajectory(_scaled(fast, 1.7), lim).jerk_energy()
    assert ja == pytest.approx(jb, rel=1e-6) and ja == pytest.approx(jc, rel=1e-6)
    # a stop (hover) in the original stays a stop: rest-to-rest pieces
    stop = fast.then(hold(pts[-1], float(fast.yaw(fast.duration_s)), 5.0)).then(
        min_jerk_through(pts[::-1], None, None, None, (0, 0, 0), (0, 0, 0), lim,
                         yaw_rad=np.full(5, float(fast.yaw(fast.duration_s)))))
    rt = retime_trajectory(stop, lim, RetimeParams(chunk_knots=3))
    mid = [k for k in np.asarray(rt.t0_s) if np.linalg.norm(rt.position(k) - pts[-1]) < 1e-6]
    assert mid and np.linalg.norm(rt.derivative(mid[0], 1)) < 1e-9
    assert not rt.check_limits(lim)


def test_j_at_equal_time_is_exact_for_a_uniform_time_scaling():
    pts = np.array([[0, 0, 10], [10, 0, 10], [10, 10, 12.0]])
    tr = min_jerk_through(pts)
    t = tr.duration_s
    assert energy_at_time(tr.jerk_energy(), t, 2 * t) == pytest.approx(
        _scaled(tr, 2.0).jerk_energy(), rel=1e-9)


# ----------------------------------------------------------------------------- oblique survey


def test_oblique_altitude_gives_the_survey_gsd_over_the_roofs_and_clears_a_pole():
    from planner.mission import safe_space

    params = PlannerParams()
    cam = params.camera
    pitch_mm = cam.sensor_width_mm / cam.image_width_px
    op = ObliqueParams(gsd_fraction=0.5)
    flat = box_scene(40.0, (((0.0, 0.0), (20.0, 20.0, 10.0)), ((30.0, 0.0), (10.0, 10.0, 6.0))))
    assert roof_level_m(flat, op) == pytest.approx(10.0)  # the larger roof, by area
    z = survey_altitude_m(flat, params, op)
    gsd = (z - 10.0) * pitch_mm / cam.focal_mm
    assert gsd == pytest.approx(op.gsd_fraction * cam.target_gsd_m, rel=1e-9)
    # a 0.6 m pole to 60 m: the roofs stay the reference; a line over the pole is raised to
    # clear it by d_clear, a line 30 m away is not
    pole = box_scene(40.0, (((0.0, 0.0), (20.0, 20.0, 10.0)), ((30.0, 0.0), (0.6, 0.6, 60.0))))
    assert roof_level_m(pole, op) == pytest.approx(10.0)
    space = safe_space(pole, params)
    eb = float(space.error_bound_m)
    zp = survey_altitude_m(pole, params, op)
    over = clear_line_z(np.array([-30.0, 0, 0]), np.array([40.0, 0, 0]), zp, space.clearance_m,
                        eb, params, pole.top_z_m, op)
    need = params.safety.d_clear_m + op.clear_margin_m
    assert 60.0 + need <= over + eb + 1e-6 and over <= 60.0 + need + eb + op.raise_step_m
    line = np.column_stack([np.linspace(-30, 40, 300), np.zeros(300), np.full(300, over)])
    assert float(np.min(space.clearance_m(line))) - eb >= params.safety.d_clear_m
    away = clear_line_z(np.array([-30.0, -30, 0]), np.array([40.0, -30, 0]), zp,
                        space.clearance_m, eb, params, pole.top_z_m, op)
    assert away == zp


# ----------------------------------------------------------------------------- paper preset


def test_paper_preset_has_the_papers_values():
    p = with_preset(PlannerParams(), "paper")
    s = p.search
    assert (s.d_ext_small_m, s.r_neib_small_m, s.d_ext_large_m, s.r_neib_large_m) == (7, 5, 10, 7)
    assert (s.d_end_m, s.b1, s.b2, s.b3, s.energy_budget) == (30, 9, 15, 1, 65)
    assert not s.level_tangent and s.neighbour_z_scale == 1.0 and not s.mid_captures
    assert s.time_price_jref_per_s == 0.0 and s.balance_slack_s is None
    r = p.recon
    assert (r.h_max, r.k3, r.k7, r.good_h, r.target_fraction) == (20, 0.24, 0.4, 12, 0.92)
    a = p.allocation
    assert (a.k4, a.k5, a.k6) == (0.2, 0.8, 0.1)
    assert (p.rlm.r0_m, p.rlm.n_tasks_small, p.rlm.n_tasks_large) == (5, 7, 12)
    assert with_preset(PlannerParams(), "default") == PlannerParams()
    assert "paper" in PRESETS
    with pytest.raises(ValueError, match="unknown preset"):
        with_preset(PlannerParams(), "fast")


def test_coarse_samples_preset_changes_only_the_planning_samples():
    base = PlannerParams()
    p = with_preset(base, "coarse-samples")
    assert p.sampling.density_per_m2 < base.sampling.density_per_m2
    assert p.sampling.model_copy(update={"density_per_m2": base.sampling.density_per_m2}) \
        == base.sampling
    assert p.model_copy(update={"sampling": base.sampling}) == base


def test_photo_economy_preset_flies_further_and_prunes_back_to_the_default_target():
    base = PlannerParams()
    p = with_preset(base, "photo-economy")
    assert p.recon.target_fraction > base.recon.target_fraction
    assert p.search.prune_split_pass and p.search.reaim_captures and p.search.reaim_keep_smaller
    assert p.search.prune_split_target == base.recon.target_fraction
    assert p.search.time_price_jref_per_s > base.search.time_price_jref_per_s
    assert p.search.energy_budget > base.search.energy_budget  # J grows with the time price
    assert p.model_copy(update={"recon": base.recon, "search": base.search}) == base
