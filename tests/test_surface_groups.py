"""Surface groups and the no-group-left-unseen stop rule (planner.recon.surface_groups,
planner.mission.group_rule)."""

from __future__ import annotations

import numpy as np
import pytest
from scene_helpers import box_scene
from search_helpers import demo_prep

from daemon.reconstruct import building_ids
from planner.mission import (
    REQUIRED,
    UNREACHABLE,
    GroupRule,
    assign_earliest,
    build_rule,
    pass_exit,
    plan_mission,
)
from planner.mission.group_rule import group_rule
from planner.params import PlannerParams, ReconParams, RlmParams
from planner.recon import Camera, Occlusion, face_buildings, orientation_of, reachable_share
from planner.recon.surface_groups import surface_groups
from planner.scene import sample_surface
from planner.search import StartState

TOWER_ROOF = "building 1 up"  # demo's 10 x 10 x 24 m tower at (4, 18)
# the small scene of the end-to-end test: a slender tower beside a low building
SMALL_HALF_M = 20.0
SMALL_TOWER = ((0.0, 0.0), (8.0, 8.0, 28.0))
SMALL_LOW = ((12.0, 0.0), (8.0, 8.0, 6.0))
SMALL_ROOF = "building 0 up"  # the tower's


def _on(params: PlannerParams, **recon: object) -> PlannerParams:
    return params.model_copy(update={"recon": params.recon.model_copy(update=recon)})


def test_orientation_classes() -> None:
    n = np.array([[0, 0, 1], [0, 0, -1], [1, 0, 0], [0, 1, 0], [-1, 0, 0], [0, -1, 0],
                  [0.6, 0, 0.8], [0.87, 0, 0.49], [0.7, 0.72, 0]], dtype=float)
    n /= np.linalg.norm(n, axis=1)[:, None]
    # up, down, E, N, W, S; 37 deg slope: up; 61 deg: wall E; azimuth 46 deg: N sector
    assert orientation_of(n, 0.5, 4).tolist() == [0, 1, 2, 3, 4, 5, 0, 2, 3]


def test_groups_of_a_box_and_building_ids_match_the_reconstruction_bench() -> None:
    scene = box_scene(20.0, (((0.0, 0.0), (10.0, 10.0, 10.0)), ((12.0, 0.0), (4.0, 4.0, 6.0))))
    samples = sample_surface(scene, PlannerParams().sampling)
    g = surface_groups(scene, samples, ReconParams())
    assert np.array_equal(face_buildings(scene), building_ids(scene))
    assert sorted(g.name) == sorted(f"building {b} {o}" for b in (0, 1)
                                    for o in ("up", "wall E", "wall N", "wall W", "wall S"))
    assert (g.label[samples.is_ground] == -1).all()
    assert (g.label[~samples.is_ground] >= 0).all()
    roof = g.members(g.name.index("building 0 up"))
    assert np.allclose(samples.points[roof, 2], 10.0)
    hp = np.zeros(len(samples.points))
    hp[roof] = 20.0
    cov = g.coverage(hp, 12.0)
    assert cov[g.name.index("building 0 up")] == 1.0 and cov.sum() == 1.0


def test_reachable_share_sees_a_roof_from_above_and_never_an_underside() -> None:
    scene = box_scene(20.0, (((0.0, 0.0), (10.0, 10.0, 10.0)),))
    cam = Camera()
    occ = Occlusion(scene.mesh)
    xs = np.linspace(-10.0, 10.0, 5)
    above = np.array([(x, y, 25.0) for x in xs for y in xs])
    roof = np.array([(x, y, 10.0) for x in (-3.0, 0.0, 3.0) for y in (-3.0, 0.0, 3.0)])
    up = np.tile([0.0, 0.0, 1.0], (len(roof), 1))
    share, reach = reachable_share(roof, up, above, cam, occ, 2)
    assert share == 1.0 and reach.all()
    # the same points facing down (an eave's underside) from cameras above: none
    share, reach = reachable_share(roof - 0.1 * up, -up, above, cam, occ, 2)
    assert share == 0.0 and not reach.any()
    # a roof under the box's own roof (inside the solid): occluded from everywhere above
    share, _ = reachable_share(roof - 5.0 * up, up, above, cam, occ, 1)
    assert share == 0.0


def test_rule_blocks_the_old_stop_on_an_unseen_roof_and_tasks_it_from_above() -> None:
    prep = demo_prep()
    params = _on(PlannerParams(), group_stop=True)
    rule = group_rule(prep, params, 4.0)
    assert isinstance(rule, GroupRule)
    roof = rule.groups.name.index(TOWER_ROOF)
    assert rule.status[roof] == REQUIRED and rule.reach[roof] >= rule.target
    idx = rule.groups.members(roof)
    # everything covered but the tower's roof: the paper's test stops, the group rule does not
    hp = np.full(prep.n_samples, 20.0)
    hp[idx] = 0.0
    # the paper's test (ReconState.coverage_fraction: the share at h' >= good_h) is met
    assert np.mean(hp >= params.recon.good_h) >= params.recon.target_fraction
    assert not rule.satisfied(hp)
    assert rule.short(hp).tolist() == [roof]
    tasks, groups = rule.tasks(hp, 7)
    pts = prep.samples.points[idx]
    assert groups.tolist() == [roof]  # one standoff point per short group, above the roof
    assert np.allclose(tasks[:, 2], pts[:, 2].mean() + params.rlm.group_task_standoff_m)
    assert np.allclose(tasks[0, :2], pts[:, :2].mean(axis=0), atol=0.5)
    hp[idx] = 20.0
    assert rule.satisfied(hp)


def test_a_group_that_no_candidate_sees_is_reported_unreachable() -> None:
    prep = demo_prep()
    far = np.array([[500.0, 500.0, 30.0]])  # no candidate within d_max of any building
    rule = build_rule(prep.scene, prep.samples, prep.camera, far,
                      _on(PlannerParams(), group_stop=True), 4.0)
    assert rule is not None
    big = rule.groups.size >= PlannerParams().recon.group_min_samples
    assert all(rule.status[g] == UNREACHABLE for g in np.flatnonzero(big))
    assert rule.satisfied(np.zeros(prep.n_samples))  # nothing required: the rule never blocks


def test_group_tasks_go_to_the_vehicle_that_arrives_first_one_group_per_vehicle() -> None:
    tasks = np.array([[0.0, 0, 30], [6, 0, 30], [100, 0, 10]])
    starts = np.array([[0.0, 50, 10], [0, 10, 10], [100, 20, 10]])
    seqs = assign_earliest(tasks, [4, 4, 9], starts, [100.0, 300.0, 110.0], 4.0)
    assert seqs == [[0, 1], [], [2]]



def test_group_service_time_shares_a_round_between_vehicles() -> None:
    # three one-task groups 10 m apart, A 10 m before the first at t = 100 s, B at the last's
    # side at 125 s; 4 m/s: A reaches them at 102.5 / 105 / 107.5 s counting travel only, so it
    # gets all three (town's round 33, h-photo11); counting 30 s at each group, B (there at
    # 130 s) is earlier for the second (A: 135 s), and A takes the third (137.5 against 162.5 s)
    tasks = np.array([[10.0, 0, 10], [20, 0, 10], [30, 0, 10]])
    starts = np.array([[0.0, 0, 10], [40, 0, 10]])
    assert assign_earliest(tasks, [1, 2, 3], starts, [100.0, 125.0], 4.0) == [[0, 1, 2], []]
    assert assign_earliest(tasks, [1, 2, 3], starts, [100.0, 125.0], 4.0, 30.0) == [[0, 2], [1]]


def test_a_pass_runs_on_over_a_roof_and_along_a_wall() -> None:
    standoff = np.array([0.0, 0.0, 30.0])
    up, east = np.array([0.0, 0.0, 1.0]), np.array([1.0, 0.0, 0.0])
    # a roof: straight on, the way the vehicle comes (from the south-west)
    exit_xyz = pass_exit(standoff, up, [-30.0, -30.0, 10.0], 18.0)
    assert np.allclose(exit_xyz, [18.0 / np.sqrt(2), 18.0 / np.sqrt(2), 30.0])
    # a wall facing east, the vehicle in front of it and to the south: along the wall, north
    exit_xyz = pass_exit(standoff, east, [30.0, -30.0, 10.0], 18.0)
    assert np.allclose(exit_xyz, [0.0, 18.0 / np.sqrt(2), 30.0])
    # straight at the wall: no pass; at the standoff point: no pass
    assert np.allclose(pass_exit(standoff, east, [30.0, 0.0, 10.0], 18.0), standoff)
    assert np.allclose(pass_exit(standoff, up, [0.0, 0.0, 12.0], 18.0), standoff)


def test_the_rings_retired_keys_of_older_plan_files_load_other_unknown_keys_do_not() -> None:
    old = {"group_task_points": 3, "group_task_ring_factor": 0.5}
    assert RlmParams.model_validate(old) == RlmParams()
    with pytest.raises(ValueError, match="group_task_pointz"):
        RlmParams.model_validate({"group_task_pointz": 3})


def test_a_round_of_group_tasks_is_one_pass_over_the_roof_not_a_loop() -> None:
    """The tower roof's round of demo from a vehicle north-east of the tower at the task's
    height, heading south-west (as demo's uav3 came, planner.mission.group_pass): its searches,
    run as the planner runs them, fly over the roof and no more than 1.5 x the straight distance
    to their last task. With the ring of three tasks it replaced, the third search, its task
    behind the vehicle, flew 28 hops around the scene: 315 m for a task 42 m away."""
    prep = demo_prep()
    rule = group_rule(prep, _on(PlannerParams(), group_stop=True), 4.0)
    assert rule is not None
    roof = rule.groups.name.index(TOWER_ROOF)
    hp = np.full(prep.n_samples, 20.0)
    hp[rule.groups.members(roof)] = 0.0
    standoffs, _ = rule.tasks(hp, 7)
    start = np.array([30.0, 52.0, 36.0])
    seqs, tasks = rule.assign(start[None, :], [0.0], 4.0)
    state = StartState(start, np.array([-3.1, -2.5, 0.0]), np.zeros(3), 0.0, None)
    path = [start]
    for ti in seqs[0]:
        with prep.search:  # its worker thread ends with each search
            res = prep.search.search(state, tasks[ti, :2], [], [], rule.d_end_m,
                                     task_z_m=float(tasks[ti, 2]), task_z_tol_m=rule.z_tol_m)
        assert res.reached, res.reason
        end = res.steps[-1]
        path += [s.end_pos for s in res.steps]
        state = StartState(end.end_pos.copy(), end.end_vel.copy(), np.zeros(3),
                           state.t_s + sum(s.T_s for s in res.steps), None)
    pts = np.array(path)
    length = np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
    assert length <= 1.5 * np.linalg.norm(tasks[seqs[0][-1], :2] - start[:2])
    # a view above the roof: nearer its centre than its farthest sample (its corner)
    roof_xy = prep.samples.points[rule.groups.members(roof), :2]
    corner = np.linalg.norm(roof_xy - standoffs[0, :2], axis=1).max()
    assert np.linalg.norm(pts[:, :2] - standoffs[0, :2], axis=1).min() <= corner


def test_tower_roof_unseen_when_the_old_rule_stops_covered_with_the_new(
        monkeypatch: pytest.MonkeyPatch) -> None:
    """One plan with the rule, on a slender 8 x 8 x 28 m tower beside an 8 x 8 x 6 m building
    (demo's tower roof in small, one vehicle): at the first round of group tasks (the moment the
    paper's test alone stops, as without ``group_stop``) the tower's roof is unseen; at the end
    it is covered."""
    seen: list[float] = []
    real = GroupRule.tasks

    def spy(self: GroupRule, h_prime: np.ndarray, n_tasks: int) -> object:
        if not seen:
            seen.append(float(self.coverage(h_prime)[self.groups.name.index(SMALL_ROOF)]))
        return real(self, h_prime, n_tasks)

    monkeypatch.setattr(GroupRule, "tasks", spy)
    scene = box_scene(SMALL_HALF_M, (SMALL_TOWER, SMALL_LOW))
    # the roof has about 22 samples: required here (demo's default 20 would be marginal)
    params = _on(PlannerParams(), group_stop=True, group_min_samples=10)
    launch = np.array([[-SMALL_HALF_M + 3.0, -SMALL_HALF_M + 3.0, 0.0]])
    plan = plan_mission(scene, params, 1, launch, 0, None)
    rows = {r["name"]: r for r in plan.metrics["surface_groups"]}
    assert seen and seen[0] < 0.05  # what the old stop rule left: the roof unseen
    assert rows[SMALL_ROOF]["status"] == REQUIRED
    assert rows[SMALL_ROOF]["coverage"] >= params.recon.target_fraction - \
        params.recon.group_coverage_slack
    assert plan.completion is not None and plan.completion.complete
    assert all(r["coverage"] >= 0.6 or r["status"] != REQUIRED for r in rows.values())


def test_rule_off_by_default_and_on_a_scene_without_buildings() -> None:
    assert group_rule(demo_prep(), PlannerParams(), 4.0) is None
    flat = box_scene(20.0, ())
    assert surface_groups(flat, sample_surface(flat, PlannerParams().sampling),
                          ReconParams()).n_groups == 0
