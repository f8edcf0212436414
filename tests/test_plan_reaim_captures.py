"""Re-aiming the camera after planning (issue 13, part 2; planner.mission.reaim_captures).

On a box scene planned with two vehicles (pruning off), the photos chosen again along the
flown trajectories:

- cover what the pass claims on the planner's samples: h' of the selection and of the planned
  photos from fresh ReconStates without a storage cap (the selection's checked against
  planner.recon.heuristic.reference_h, pair by pair, on a third of the samples): its share at
  h' >= good_h and its sum of min(h', keep_h) reach the planned photos' (the report's figures
  agree);
- respect every limit: each photo on its vehicle's trajectory at its time and heading (the plan
  check), its gimbal pitch inside the gimbal's range, two photos of one vehicle at least
  ``min_capture_interval_s`` apart;
- in plan_mission (``reaim_captures`` on): the trajectories are the ones planned without it, the
  plan is valid and complete, and its file reads back; with ``reaim_keep_smaller`` (default)
  a selection that ends with more photos than planned (here: pruning off) gives way to the
  planned photos, and with it off
  the selection is kept whatever its size.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.frames import wrap_angle_rad
from planner.io import read_plan, write_plan
from planner.mission import interval_ok, keep_level_h, pitch_grid_rad, plan_mission
from planner.mission.reaim_captures import reaim_captures
from planner.params import PlannerParams
from planner.recon import ReconState, h_prime_of, reference_h
from planner.yardstick import check_plan

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _params(reaim: bool) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={
        "allocation": p.allocation.model_copy(update={"iterations": 30}),
        "search": p.search.model_copy(update={"prune_captures": False, "reaim_captures": reaim,
                                              "reaim_dt_s": 2.0})})


def _h_prime_reference(prep: Any, caps: list[Any], points: np.ndarray) -> np.ndarray:
    """h' of the samples ``points`` (indices) from scratch, pair by pair (no storage cap)."""
    rp = prep.params.recon.model_copy(update={"max_obs_per_point": 10**6})
    views = [(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad) for c in caps]
    where = np.full(len(prep.samples.points), -1)
    where[points] = np.arange(points.size)
    vis = [where[i][where[i] >= 0] for i in (prep.visibility.visible(*v) for v in views)]
    h = reference_h(views, np.asarray(prep.samples.points)[points],
                    np.asarray(prep.samples.normals)[points], vis, rp, prep.camera.d_max_m)
    return h_prime_of(h, rp)


def _h_prime_state(prep: Any, caps: list[Any]) -> np.ndarray:
    """h' of every sample by a fresh ReconState without a storage cap (checked against
    reference_h on a third of the samples)."""
    rp = prep.params.recon.model_copy(update={"max_obs_per_point": len(caps) + 1})
    rs = ReconState(prep.samples, prep.camera, prep.visibility, rp)
    for c in caps:
        rs.commit(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
    return np.asarray(rs.h_prime)


@pytest.fixture(scope="module")
def planned() -> Any:
    return plan_mission(_scene(), _params(False), 2, LAUNCH, 4)


def test_the_reselected_photos_cover_what_they_claim_and_respect_every_limit(
        planned: Any) -> None:
    p = _params(True)
    prep = mission_prep.prepare(_scene(), p)
    trs = [v.trajectory for v in planned.vehicles]
    photos = [list(v.captures) for v in planned.vehicles]
    out, rep = reaim_captures(trs, photos, prep.samples, prep.camera, prep.visibility,
                              p.recon, p.search)
    flat_in = [c for v in photos for c in v]
    flat = [c for v in out for c in v]
    assert rep.n_before == len(flat_in) and rep.n_after == len(flat) > 0
    assert rep.n_candidates > len(flat_in)
    keep = keep_level_h(p.search, p.recon)
    before, after = _h_prime_state(prep, flat_in), _h_prime_state(prep, flat)
    some = np.arange(0, len(after), 3)  # the pure-python reference is slow: a third
    assert np.allclose(_h_prime_reference(prep, flat, some), after[some], atol=1e-6)
    good = p.recon.good_h
    assert np.mean(after >= good) >= np.mean(before >= good) - 1e-9
    q_before = float(np.minimum(before, keep).sum())
    q_after = float(np.minimum(after, keep).sum())
    assert q_after >= q_before - 1e-6 * q_before
    assert rep.coverage_after == pytest.approx(np.mean(after >= good), abs=1e-9)
    assert rep.quality_after == pytest.approx(q_after, rel=1e-6)
    lo = math.radians(p.camera.gimbal_pitch_min_deg) - 1e-9
    hi = math.radians(p.camera.gimbal_pitch_max_deg) + 1e-9
    grid = pitch_grid_rad(p.camera, p.search.reaim_pitch_step_deg)
    assert grid.min() >= lo and grid.max() <= hi and len(grid) > len(p.camera.pitch_set_deg)
    for tr, caps in zip(trs, out, strict=True):
        assert [c.t_s for c in caps] == sorted(c.t_s for c in caps)
        assert interval_ok(caps, p.search.min_capture_interval_s)
        assert np.all(np.diff([c.t_s for c in caps]) >= p.search.min_capture_interval_s - 1e-6)
        for c in caps:
            assert tr.start_s <= c.t_s <= tr.duration_s
            assert np.linalg.norm(tr.position(c.t_s) - c.pos_enu) < 1e-9
            assert abs(wrap_angle_rad(float(tr.yaw(c.t_s)) - c.yaw_rad)) < 1e-9
            assert lo <= c.gimbal_pitch_rad <= hi
    # not only the planned photos back: some are new (re-aimed or moved)
    keys = {(round(c.t_s, 6), round(c.gimbal_pitch_rad, 6)) for c in flat_in}
    assert any((round(c.t_s, 6), round(c.gimbal_pitch_rad, 6)) not in keys for c in flat)


def test_a_mission_planned_with_reaiming_keeps_its_trajectories_and_stays_valid(
        planned: Any, tmp_path: Path) -> None:
    p = _params(True)
    plan = plan_mission(_scene(), p, 2, LAUNCH, 4)
    rep = plan.metrics["capture_reaiming"]
    assert rep["n_before"] == sum(len(v.captures) for v in planned.vehicles)
    # reaim_keep_smaller (default): a selection with more photos than planned is not kept
    assert rep["kept"] == ("planned" if rep["n_after"] > rep["n_before"] else "reaimed")
    n_kept = rep["n_before"] if rep["kept"] == "planned" else rep["n_after"]
    assert n_kept == sum(len(v.captures) for v in plan.vehicles)
    if rep["kept"] == "planned":
        assert [[(c.t_s, c.gimbal_pitch_rad) for c in v.captures] for v in plan.vehicles] == [
            [(c.t_s, c.gimbal_pitch_rad) for c in v.captures] for v in planned.vehicles]
    for a, b in zip(plan.vehicles, planned.vehicles, strict=True):
        assert np.array_equal(a.trajectory.coeffs, b.trajectory.coeffs)
        assert np.array_equal(a.trajectory.T_s, b.trajectory.T_s)
    assert plan.completion is not None and plan.completion.complete, plan.completion
    prep = mission_prep.prepare(_scene(), p)
    assert check_plan(plan, p, prep.space.clearance_m, prep.space.error_bound_m) == []
    back = read_plan(write_plan(plan, tmp_path / "reaimed.plan.json"))
    assert [len(v.captures) for v in back.vehicles] == [len(v.captures) for v in plan.vehicles]


def test_without_keep_smaller_the_selection_is_kept_whatever_its_size(planned: Any) -> None:
    p = _params(True)
    p = p.model_copy(update={"search": p.search.model_copy(update={"reaim_keep_smaller": False})})
    plan = plan_mission(_scene(), p, 2, LAUNCH, 4)
    rep = plan.metrics["capture_reaiming"]
    assert rep["kept"] == "reaimed"
    assert rep["n_after"] == sum(len(v.captures) for v in plan.vehicles)


def test_with_a_stop_fraction_the_guard_half_stops_it_and_the_other_half_chooses(
        planned: Any) -> None:
    """``reaim_stop_fraction``: the greedy stops at the first photo that brings the guard half
    (planner.mission.prune_captures.guard_half) to the share asked, from scratch; before it,
    the guard half was short of it; the gains count the other half only, so a selection
    asked for more of the guard half takes more photos."""
    from planner.mission import guard_half

    prep = mission_prep.prepare(_scene(), _params(True))
    trs = [v.trajectory for v in planned.vehicles]
    photos = [list(v.captures) for v in planned.vehicles]
    good = prep.params.recon.good_h
    g = guard_half(len(prep.samples.points))
    sizes = []
    for frac in (0.6, 0.8):
        sp = prep.params.search.model_copy(update={"reaim_stop_fraction": frac})
        out, rep = reaim_captures(trs, photos, prep.samples, prep.camera, prep.visibility,
                                  prep.params.recon, sp)
        flat = [c for v in out for c in v]
        assert rep.n_after == len(flat)
        sizes.append(len(flat))
        h_all = _h_prime_state(prep, flat)
        assert np.mean(h_all[g] >= good) >= frac - 1e-9
        # the pick order is not in the plan: drop each photo in turn, one of them leaves the
        # guard half short (the greedy stopped as soon as it held)
        short = [np.mean(_h_prime_state(prep, [c for c in flat if c is not k])[g] >= good)
                 < frac for k in flat]
        assert any(short)
        for caps in out:
            assert interval_ok(caps, sp.min_capture_interval_s)
    assert sizes[0] < sizes[1]
