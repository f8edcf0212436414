"""The camera's interval across a re-plan's cut (planner.mission.replan): a re-plan's track
starts at the cut, so its new photos are spaced from the last photo the vehicle keeps before it
(``Track.t_prior_capture_s``, from ``last_photo_before_s``), not only from the photos after it.

- a viewpoint 1.5 s after that photo is flown through without a photo (planner.mission.legs),
  one 2.5 s after it is taken;
- a re-plan cut 0.5 s after a photo yields, with the kept part of the plan, every vehicle's
  capture gaps >= the interval (as check_plan and the flight gate require). On the box fixture
  main's re-plan already met it here (its first new photo came 3.8 s later), so this one is a
  guard; the first test is the one that failed without the fix.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from replan_helpers import REPLAN, box_plan, box_prep, drop_inputs

from planner.io import VehiclePlan
from planner.mission import Track, apply_search, last_photo_before_s
from planner.mission.replan import replan
from planner.search import SearchResult, Step, quintic_coeffs
from planner.yardstick import capture_interval_problems

INTERVAL_S = box_prep().params.search.min_capture_interval_s
PHOTO_LAG_S = 0.5  # the cut comes this long after a photo


def _viewpoint_step(p0: np.ndarray, v0: np.ndarray, T_s: float, yaw_rad: float,
                    pitch_rad: float) -> Step:
    """A search step of T_s at constant velocity ending at a viewpoint."""
    p1 = p0 + v0 * T_s
    z = np.zeros((1, 3))
    co = quintic_coeffs(p0[None, :], v0[None, :], z, p1[None, :], v0[None, :], z,
                        np.array([T_s]))[0]
    return Step(co, T_s, p1, v0.copy(), 0, yaw_rad, pitch_rad, 1.0)


def test_a_viewpoint_within_the_interval_of_the_photo_before_the_cut_is_flown_through() -> None:
    plan, prep = box_plan(), box_prep()
    vp = plan.vehicle("uav3")
    cap = vp.captures[3]
    ts = float(cap.t_s) + PHOTO_LAG_S
    done, states, _ = drop_inputs(plan, "uav2", ts, ts)
    prior = last_photo_before_s(vp, done["uav3"], ts)
    assert prior == float(cap.t_s)
    p0, v0 = (np.asarray(x, dtype=np.float64) for x in states["uav3"][:2])
    tr = Track(vid="uav3", launch=np.asarray(vp.launch_enu, dtype=np.float64),
               start=np.asarray(vp.trajectory.position(0.0)), pos=p0, vel=v0, t_end=ts,
               t_prior_capture_s=prior)
    early = INTERVAL_S - PHOTO_LAG_S - 0.5  # the viewpoint 1.5 s after the photo
    late = 1.0  # and the next one 2.5 s after it
    s1 = _viewpoint_step(tr.pos, v0, early, float(cap.yaw_rad), float(cap.gimbal_pitch_rad))
    s2 = _viewpoint_step(s1.end_pos, v0, late, float(cap.yaw_rad), float(cap.gimbal_pitch_rad))
    pristine = prep.recon
    prep.recon = prep.search.recon = pristine.copy()  # apply_search commits: on a copy
    try:
        apply_search(tr, SearchResult([s1, s2], True, 0, "test"), prep)
    finally:
        prep.recon = prep.search.recon = pristine
        prep.search.invalidate()
    times = [c[0] for c in tr.captures]
    assert all(t - prior >= INTERVAL_S for t in times), (prior, times)
    assert np.isclose(times[0], ts + early + late), times  # the second viewpoint is taken


def test_a_replan_cut_just_after_a_photo_keeps_every_gap_at_the_interval() -> None:
    plan, prep = box_plan(), box_prep()
    vp = plan.vehicle("uav3")
    ts = float(vp.captures[3].t_s) + PHOTO_LAG_S
    done, states, kos = drop_inputs(plan, "uav2", ts, ts)
    res = replan(plan, prep, done, states, ts, ["uav2"], kos, REPLAN)
    # new photos after the cut on a vehicle that took one within the interval before it: the
    # guard can fail (uav3, or uav1 whose photo came 0.55 s before the cut on the plan of the
    # AVX-512 machine since 2026-12-25)
    recent = [vid for vid in res.captures
              if (t := last_photo_before_s(plan.vehicle(vid), done[vid], ts)) is not None
              and ts - t < INTERVAL_S]
    assert "uav3" in recent and any(res.new_captures[vid] > 0 for vid in recent), recent
    for vid, new in res.captures.items():
        old = plan.vehicle(vid)
        caps = [c for c in old.captures if c.t_s <= ts] + sorted(new, key=lambda c: c.t_s)
        merged = VehiclePlan(vid, old.launch_enu, res.trajectories[vid], caps)  # spliced
        assert capture_interval_problems(merged, INTERVAL_S) == [], vid
