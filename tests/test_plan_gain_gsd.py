"""Where the planner takes its photos: the GSD limit of the capture gain (issues 13 and 15).

- ``ReconState.marginal_gain`` under ``set_gain_gsd_limit`` is the rise of sum min(h', cap)
  (+ k7 per new point) over the points the photo resolves at the target GSD only
  (d / cos(incidence) <= limit, computed here from the samples themselves), and less than the
  unlimited gain where the photo also sees points beyond it; the capped query per direction is
  its reference twin's; h itself (commit) does not depend on the limit;
- ``prepare`` sets the limit from ``SearchParams.capture_gain_gsd_factor`` (x d_max), and not
  with the factor None nor in the paper preset (no gain rule);
- planned with the limit, the photos see a smaller share of their points beyond it than
  planned without, and the plan still reaches its coverage target (a task whose search gives
  its vehicle nothing goes to the nearest other vehicle in the same round,
  planner.mission.balance.hand_over, instead of being offered to it again and again);
- ``ImageRange.far_share`` (a photo's image beyond d_max) is its from-scratch twin's.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.mission import plan_mission
from planner.params import PlannerParams
from planner.presets import with_preset
from planner.recon import (
    ImageRange,
    Occlusion,
    ReconState,
    h_prime_of,
    reference_far_share,
    reference_query,
)

LAUNCH = np.array([[-15.0, -18.0, 0.0], [15.0, -18.0, 0.0]])
CAP_H = 14.0


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def _params(**search: Any) -> PlannerParams:
    p = PlannerParams()
    search = {"prune_captures": False, **search}
    return p.model_copy(update={"search": p.search.model_copy(update=search),
                                "allocation": p.allocation.model_copy(update={"iterations": 30})})


def _resolved(prep: Any, pos: Any, limit_m: float) -> Any:
    """(n,) bool: samples with |s - v| / cos(incidence) <= limit_m, from the samples alone."""
    pts = np.asarray(prep.samples.points, dtype=np.float64)
    nrm = np.asarray(prep.samples.normals, dtype=np.float64)
    d = np.asarray(pos, dtype=np.float64) - pts
    dist = np.linalg.norm(d, axis=1)
    cos_t = np.einsum("ij,ij->i", nrm, d) / np.maximum(dist, 1e-12)
    return dist <= limit_m * cos_t + 1e-4


def test_the_gain_counts_only_points_resolved_at_the_target_gsd() -> None:
    prep = mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=None))
    recon, k7 = prep.recon, prep.params.recon.k7
    limit = prep.camera.d_max_m
    rng = np.random.default_rng(5)
    views = prep.candidates[rng.choice(len(prep.candidates), 30, replace=False)]
    smaller = 0
    for pos in views:
        _, yaw, pitch = recon.best_direction(pos)
        free = recon.marginal_gain(pos, yaw, pitch, CAP_H)
        recon.set_gain_gsd_limit(limit)
        g = recon.marginal_gain(pos, yaw, pitch, CAP_H)
        recon.set_gain_gsd_limit(None)
        res = _resolved(prep, pos, limit)
        hp0 = np.minimum(h_prime_of(recon.h, recon.params), CAP_H)
        new0 = recon.n_observations == 0
        vid = recon.commit(pos, yaw, pitch)
        seen = np.zeros(recon.n_points, dtype=bool)
        seen[recon.view_points(vid)] = True
        hp1 = np.minimum(h_prime_of(recon.h, recon.params), CAP_H)
        expect = float((hp1 - hp0)[res].sum() + k7 * np.count_nonzero(new0 & seen & res))
        assert g == pytest.approx(expect, rel=1e-4, abs=1e-3)
        assert g <= free + 1e-6
        smaller += int(g < free - 1e-3)
    assert smaller > 0, "no view saw a point beyond the limit: the test shows nothing"


def test_the_capped_query_with_the_limit_is_its_reference_and_h_ignores_it() -> None:
    prep = mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=1.0))
    recon = prep.recon
    assert recon.gain_gsd_limit_m == pytest.approx(prep.camera.d_max_m)
    free = ReconState(prep.samples, prep.camera, prep.visibility, prep.params.recon)
    rng = np.random.default_rng(8)
    for pos in prep.candidates[rng.choice(len(prep.candidates), 20, replace=False)]:
        fast, _ = recon.query(pos, CAP_H)
        ref, _ = reference_query(recon, pos, CAP_H)
        np.testing.assert_allclose(fast, ref, rtol=1e-5, atol=1e-4 * max(1.0, ref.max()))
        assert np.all(fast <= free.query(pos, CAP_H)[0] + 1e-3)
        _, yaw, pitch = recon.best_direction(pos)
        recon.commit(pos, yaw, pitch)
        free.commit(pos, yaw, pitch)
    np.testing.assert_array_equal(recon.h, free.h)


def test_prepare_sets_the_limit_from_the_params() -> None:
    assert mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=1.5)).recon \
        .gain_gsd_limit_m == pytest.approx(1.5 * PlannerParams().camera.d_max_m)
    assert mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=None)).recon \
        .gain_gsd_limit_m is None
    assert PlannerParams().search.capture_gain_gsd_factor is None  # off by default
    paper = with_preset(PlannerParams(), "paper")
    assert paper.search.capture_gain_gsd_factor is None
    assert mission_prep.prepare(_scene(), paper).recon.gain_gsd_limit_m is None
    with pytest.raises(ValueError, match="GSD limit"):
        mission_prep.prepare(_scene(), _params()).recon.set_gain_gsd_limit(0.0)


def _share_beyond(plan: Any, prep: Any, limit_m: float) -> float:
    """Share of the (photo, seen sample) pairs of a plan beyond the GSD limit."""
    beyond = total = 0
    for v in plan.vehicles:
        for c in v.captures:
            pos = np.asarray(c.pos_enu, dtype=np.float64)
            vs = prep.visibility.view_set(pos)
            fov = prep.camera.in_fov(pos, c.yaw_rad, c.gimbal_pitch_rad,
                                     vs.offsets.astype(np.float64) + pos)
            far = vs.dist_m[fov] > limit_m * vs.cos_incidence[fov]
            beyond += int(np.count_nonzero(far))
            total += int(far.size)
    return beyond / max(total, 1)


def test_planned_with_the_limit_the_photos_see_less_beyond_it() -> None:
    on = plan_mission(_scene(), _params(capture_gain_gsd_factor=1.0), 2, LAUNCH, 4)
    off = plan_mission(_scene(), _params(capture_gain_gsd_factor=None), 2, LAUNCH, 4)
    prep = mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=None))
    limit = prep.camera.d_max_m
    s_on, s_off = _share_beyond(on, prep, limit), _share_beyond(off, prep, limit)
    assert s_on < s_off, (s_on, s_off)
    assert off.completion is not None and off.completion.complete, off.completion


def test_planned_with_the_limit_the_plan_still_completes() -> None:
    # before planner.mission.balance.hand_over this plan stopped on "no progress" at 91.6 %:
    # in its last two rounds the allocation gave the round's one task to uav2, and no prefix of
    # uav2's path ended where it could hover while uav1 flies its plan; nothing was appended,
    # the task was not offered to uav1, and the next round repeated the same search exactly
    on = plan_mission(_scene(), _params(capture_gain_gsd_factor=1.0), 2, LAUNCH, 4)
    prep = mission_prep.prepare(_scene(), _params(capture_gain_gsd_factor=1.0))
    assert on.completion is not None and on.completion.complete, on.completion
    assert on.metrics["coverage"] >= prep.params.recon.target_fraction


def test_a_failed_task_goes_to_the_nearest_vehicle_that_has_not_tried_it() -> None:
    from planner.mission import hand_over

    tasks = np.array([[0.0, 0.0, 10.0], [30.0, 0.0, 10.0]])
    pos = np.array([[0.0, 1.0, 10.0], [28.0, 0.0, 10.0], [5.0, 0.0, 10.0]])
    queues: list[list[int]] = [[], [1], []]
    assert hand_over(queues, 0, pos, tasks, exclude={0}) == 2  # uav1 failed: uav3 is nearest
    assert queues == [[], [1], [0]]
    assert hand_over(queues, 0, pos, tasks, exclude={0, 1}) == 2  # not queued twice
    assert queues == [[], [1], [0]]
    queues = [[], [], [1]]
    assert hand_over(queues, 0, pos, tasks, exclude={0, 1}) == 2  # first in the queue
    assert queues == [[], [], [0, 1]]
    assert hand_over(queues, 1, pos, tasks, exclude={1}) == 2  # 25 m against uav1's 30 m
    assert queues == [[], [], [1, 0]]
    assert hand_over(queues, 0, pos, tasks, exclude={0, 1, 2}) is None
    assert queues == [[], [], [1, 0]]
    with pytest.raises(ValueError, match="pos_enu"):
        hand_over(queues, 0, pos[:2], tasks)


def test_far_share_is_its_reference() -> None:
    scene = box_scene(200.0, (((60.0, 0.0), (10.0, 10.0, 10.0)), ((-20.0, 30.0), (8.0, 8.0, 30.0))))
    prep = mission_prep.prepare(_scene(), PlannerParams())
    ir = ImageRange(Occlusion(scene.mesh), prep.camera, grid=(6, 4))
    rng = np.random.default_rng(1)
    shares = []
    for _ in range(12):
        pos = np.array([rng.uniform(-30, 30), rng.uniform(-30, 30), rng.uniform(10, 40)])
        yaw = float(rng.uniform(0, 2 * math.pi))
        pitch = float(np.radians(rng.choice([-20.0, -45.0, -70.0, -90.0])))
        s = ir.far_share(pos, yaw, pitch)
        assert s == pytest.approx(reference_far_share(scene.mesh, prep.camera, pos, yaw, pitch,
                                                      grid=(6, 4)), abs=1.0 / 24 + 1e-9)
        shares.append(s)
    assert max(shares) > 0.0 and min(shares) < max(shares)
