"""Tall and slender structures (issue 13, part 3): the built-in tower and statue, tasks with
heights on tall scenes, searches that climb, every vehicle at work."""

from __future__ import annotations

from functools import lru_cache
from typing import Any

import numpy as np
import pytest
from scene_helpers import box_scene

from planner.alloc import allocate, every_vehicle_busy
from planner.params import PlannerParams
from planner.recon import is_tall, layered_tasks, loss_map, n_tasks_for, select_tasks, tall_layers
from planner.scene import build_scene, sample_surface

# a reduced tower: 8 x 8 x 48 m on a 70 x 70 m ground (tall: 48 > 2 x 8)
TALL_BOX = ((0.0, 0.0), (8.0, 8.0, 48.0))


@lru_cache(maxsize=1)
def tall_box() -> Any:
    return box_scene(35.0, (TALL_BOX,))


def _fast() -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={"sampling": p.sampling.model_copy(update={"density_per_m2": 0.2})})


@pytest.mark.parametrize("name, size, top", [("tower", (18.0, 18.0), 96.0),
                                             ("statue", (7.65, 5.0), 20.0)])
def test_tall_scenes_are_valid_closed_meshes(name: str, size: tuple[float, float],
                                             top: float) -> None:
    s = build_scene(name)
    bm = s.buildings_mesh
    lo, hi = bm.bounds
    assert (hi - lo)[:2] == pytest.approx(size, abs=0.05)
    assert hi[2] == pytest.approx(top) and lo[2] == pytest.approx(0.0, abs=0.3)
    for part in bm.split(only_watertight=False):
        assert part.is_watertight and part.volume > 0  # closed, outward normals
    assert s.footprint_area_m2 < PlannerParams().rlm.large_scene_area_m2
    assert is_tall(s, PlannerParams(), PlannerParams().camera.d_max_m)


def test_older_scenes_keep_the_papers_horizontal_tasks() -> None:
    p = PlannerParams()
    for name in ("demo", "castle"):
        assert not is_tall(build_scene(name), p, p.camera.d_max_m)
    off = p.model_copy(update={"rlm": p.rlm.model_copy(update={"tall_aspect": None})})
    assert not is_tall(tall_box(), off, p.camera.d_max_m)


def test_tall_box_gets_tasks_at_several_heights() -> None:
    p = _fast()
    scene = tall_box()
    d_max = p.camera.d_max_m
    samples = sample_surface(scene, p.sampling)
    h0 = np.zeros(len(samples.points))
    n_t = n_tasks_for(scene, p.rlm)
    flat, _ = select_tasks(loss_map(samples, h0, p.rlm, p.recon, d_max), n_t, d_max)
    assert len(flat) == 1  # the paper's horizontal map: one task for the whole column
    cands = np.array([[0.0, 0.0, 8.0], [0.0, 0.0, 68.0]])
    layers = tall_layers(scene, p, d_max, 3, cands, 4.0)
    assert layers is not None and layers.n_layers == 3  # ceil(48 / 16)
    tasks, losses = layered_tasks(samples, h0, p, d_max, n_t, layers)
    assert len(tasks) == 3 and np.all(np.diff(losses) <= 0)
    z = np.sort(tasks[:, 2])
    assert z[0] < 16.0 and z[-1] > 36.0 and np.all(np.diff(z) > 8.0)
    # a layer whose surface is all seen gives no task any more
    hp = np.where(samples.points[:, 2] > 32.0, p.recon.h_max, 0.0)
    tasks2, _ = layered_tasks(samples, hp, p, d_max, n_t, layers)
    assert tasks2[:, 2].max() < 36.0
    # more vehicles than 16 m layers: one layer per vehicle
    more = tall_layers(scene, p, d_max, 5, cands, 4.0)
    assert more is not None and more.n_layers == 5


def test_every_vehicle_gets_work_when_there_are_enough_tasks() -> None:
    starts = np.array([[0.0, -60.0, 10.0], [15.0, -60.0, 13.0], [-15.0, -60.0, 16.0]])
    tasks = np.array([[0.0, -40.0, 10.0], [0.0, -35.0, 30.0], [0.0, -30.0, 50.0]])
    seqs = every_vehicle_busy([[0, 1, 2], [], []], tasks, starts)
    assert sorted(len(s) for s in seqs) == [1, 1, 1]
    assert sorted(t for s in seqs for t in s) == [0, 1, 2]
    assert every_vehicle_busy([[0], [1, 2]], tasks, starts[:2]) == [[0], [1, 2]]  # no-op
    assert every_vehicle_busy([[0], []], tasks[:1], starts[:2]) == [[0], []]  # too few tasks
    # the PSO itself: tasks stacked in one column in front of uav1 leave a vehicle idle
    col = np.array([[0.0, -50.0, z] for z in (10.0, 25.0, 40.0, 55.0)])
    pso = allocate(col, starts, np.zeros((3, 3)), seed=1)
    assert not all(pso)
    got = every_vehicle_busy(pso, col, starts)
    assert all(got) and sorted(t for s in got for t in s) == [0, 1, 2, 3]


def test_search_climbs_to_a_layered_task() -> None:
    from planner.mission import prepare
    from planner.search import StartState

    p = _fast()
    prep = prepare(tall_box(), p)
    start = StartState(np.array([0.0, -25.0, 10.0]), np.zeros(3), np.zeros(3), 0.0)
    with prep.search:  # its worker thread ends with the test
        flat = prep.search.search(start, np.zeros(2), [], [])
        res = prep.search.search(start, np.zeros(2), [], [], task_z_m=44.0, task_z_tol_m=8.0)
    assert flat.reached and max(s.end_pos[2] for s in flat.steps) < 30.0  # stays low
    assert res.reached
    assert res.steps[-1].end_pos[2] >= 36.0
    assert sum(s.cand >= 0 for s in res.steps) >= p.search.min_views_per_task


def test_plan_on_a_tall_box_climbs_and_keeps_every_vehicle_busy() -> None:
    from planner.mission import plan_mission

    p = _fast()
    p = p.model_copy(update={"search": p.search.model_copy(update={"max_rounds": 2})})
    launch = np.array([[0.0, -30.0, 0.0], [15.0, -30.0, 0.0], [-15.0, -30.0, 0.0]])
    plan = plan_mission(tall_box(), p, 3, launch, 0, None)
    zs = [np.array([c.pos_enu[2] for c in v.captures]) for v in plan.vehicles]
    assert all(len(z) > 0 for z in zs), "a vehicle without captures"
    assert max(float(z.max()) for z in zs) >= 40.0, "nobody climbed to the top of the box"
    times = [v.trajectory.duration_s - v.trajectory.start_s for v in plan.vehicles]
    assert min(times) >= 0.5 * max(times), times
    assert "stop_coverage" in plan.metrics


def test_the_earliest_idle_vehicle_steals_the_nearest_queued_task() -> None:
    from planner.mission import steal_task

    tasks = np.array([[0.0, 0.0, 10.0], [0.0, 0.0, 50.0], [40.0, 0.0, 10.0]])
    pos = np.array([[0.0, 0.0, 45.0], [40.0, 0.0, 12.0], [0.0, 0.0, 12.0]])
    queues: list[list[int]] = [[], [0, 1], [2]]
    assert steal_task(queues, [50.0, 120.0, 130.0], pos, tasks) == 0
    assert queues == [[1], [0], [2]]  # nearest to uav1's end (45 m up): the 50 m task
    q2: list[list[int]] = [[], [0, 1], [2]]
    assert steal_task(q2, [150.0, 120.0, 130.0], pos, tasks) is None  # a busy one is earlier
    assert steal_task(q2, [50.0, 120.0, 130.0], pos, tasks, exclude={0}) is None  # stuck
    assert q2 == [[], [0, 1], [2]]
    off = PlannerParams().model_copy(update={"search": PlannerParams().search.model_copy(
        update={"work_stealing": False})})
    assert off.search.work_stealing is False and PlannerParams().search.work_stealing is None
