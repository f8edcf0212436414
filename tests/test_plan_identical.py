"""Speed levers that leave the plan identical (issue 13, part 2: planning time), each against
its simple twin:

- ``Visibility`` remembers every set it ray-cast by the exact position: a position its LRU has
  evicted is not ray-cast again, and gets the set a store-less ``Visibility`` computes;
- ``scalar_camera_basis`` (remembered, written out for one direction) is ``camera_basis``;
- ``row_norms`` and the search's ``_norm`` are ``np.linalg.norm``, ``Visibility._key`` is the
  millimetre rounding with numpy, bit for bit;
- ``Visibility`` with 2 worker threads gives the pairs of 1 (``SearchParams.workers``), and a
  plan is the same for workers 1 and 2;
- the loss map's ``fft_convolve_same`` is ``scipy.signal.fftconvolve(mode="same")``, bit for bit;
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.params import PlannerParams
from planner.recon import Visibility, camera_basis, scalar_camera_basis


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def test_an_evicted_set_comes_back_identical_without_a_new_ray_cast() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    rng = np.random.default_rng(5)
    lattice = prep.candidates[rng.choice(len(prep.candidates), 12, replace=False)]
    off = lattice[:6] + rng.normal(0.0, 0.7, (6, 3))  # off the lattice (refit, mid-segment)
    small = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3)
    plain = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3,
                       store_max_indices=0)
    for vis in (small, plain):
        assert vis.prefetch(lattice) == 12
        for p in off:
            vis.view_set(p)
    # everything was evicted from the 3-entry LRU: only the store-less one ray-casts again
    assert small.prefetch(lattice) == 0
    assert plain.prefetch(lattice) == 12
    for p in [*lattice, *off]:
        a, b = small.view_set(p), plain.view_set(p)
        assert np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.offsets, b.offsets)
        assert np.array_equal(a.dist_m, b.dist_m)
        assert np.array_equal(a.cos_incidence, b.cos_incidence)
    assert sum(small.view_set(p).size for p in off) > 0


def test_the_remembered_camera_basis_is_the_computed_one() -> None:
    rng = np.random.default_rng(3)
    special = [(0.0, 0.0), (np.pi / 2, -np.pi / 2), (-np.pi, 0.3), (2 * np.pi, -1.5707963)]
    for yaw, pitch in [*rng.uniform(-7.0, 7.0, (500, 2)), *special]:
        for _ in range(2):  # computed, then remembered
            for a, b in zip(scalar_camera_basis(float(yaw), float(pitch)),
                            camera_basis(float(yaw), float(pitch)), strict=True):
                assert np.array_equal(a, b)
                assert not a.flags.writeable


def test_the_loss_map_convolution_is_scipys_bit_for_bit() -> None:
    from scipy.signal import fftconvolve

    from planner.recon import fft_convolve_same

    rng = np.random.default_rng(8)
    for shape_a, shape_b in (((97, 131), (41, 41)), ((50, 23), (7, 9)), ((8, 300), (31, 31)),
                             ((40, 40), (1, 1))):
        a = rng.exponential(1.0, shape_a) * (rng.random(shape_a) < 0.3)
        b = (rng.random(shape_b) < 0.7).astype(np.float64)
        assert np.array_equal(fft_convolve_same(a, b), fftconvolve(a, b, mode="same"))


def test_the_norms_and_the_rounding_are_numpys_bit_for_bit() -> None:
    from planner.arrays import row_norms
    from planner.search.hybrid_astar import _norm

    rng = np.random.default_rng(4)
    for dtype in (np.float64, np.float32):
        x = (rng.normal(0.0, 30.0, (50, 7, 3)) * rng.exponential(1.0, (50, 7, 1))).astype(dtype)
        for axis in (-1, 1, 0):
            assert np.array_equal(row_norms(x, axis), np.linalg.norm(x, axis=axis))
    for v in rng.normal(0.0, 40.0, (200, 3)):
        assert _norm(v) == float(np.linalg.norm(v))
        assert _norm(v[:2]) == float(np.linalg.norm(v[:2]))
    ties = np.array([[0.0125, -0.0125, 2.0005], [-0.0005, 0.0015, 1e5 + 0.0025]])
    for p in [*rng.uniform(-300.0, 300.0, (500, 3)), *ties]:
        r = np.round(p * 1000.0).astype(np.int64)
        assert Visibility._key(p) == (int(r[0]), int(r[1]), int(r[2]))


def test_two_worker_threads_give_the_pairs_of_one() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    rng = np.random.default_rng(9)
    pos = prep.candidates[rng.choice(len(prep.candidates), 40, replace=False)]
    one = Visibility(prep.scene.mesh, prep.samples, prep.camera, workers=1)
    two = Visibility(prep.scene.mesh, prep.samples, prep.camera, workers=2)
    c1, s1 = one._visible_pairs(pos)
    c2, s2 = two._visible_pairs(pos)
    assert two._pairs.pool is not None  # the batch was split
    n = prep.samples.points.shape[0]
    assert c1.size > 0
    assert np.array_equal(np.sort(c1.astype(np.int64) * n + s1),
                          np.sort(c2.astype(np.int64) * n + s2))


def test_a_plan_is_the_same_for_one_and_two_workers() -> None:
    import json

    from planner.io import plan_to_json
    from planner.mission import plan_mission

    p = PlannerParams()
    launch = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
    plans = []
    for workers in (1, 2):
        q = p.model_copy(update={
            "search": p.search.model_copy(update={"max_expansions_total": 40,
                                                  "workers": workers}),
            "allocation": p.allocation.model_copy(update={"iterations": 30})})
        scene = box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))
        plans.append(json.loads(plan_to_json(plan_mission(scene, q, 2, launch, 5))))
    assert sum(len(v["captures"]) for v in plans[0]["vehicles"]) > 0
    assert plans[0]["vehicles"] == plans[1]["vehicles"]


def test_the_mid_captures_batch_ray_cast_gives_the_captures_of_one_at_a_time(
        monkeypatch: Any) -> None:
    """Every ``mid_captures`` call of a plan (batch: one ``prefetch`` of the positions first)
    is run again on copies of the track and the state with its twin (batch=False) on a
    store-less, 3-entry ``Visibility`` that ray-casts one position at a time: the same count,
    the same captures and the same state, bit for bit."""
    import copy
    from types import SimpleNamespace

    import planner.mission.legs as legs
    from planner.mission import plan_mission
    from planner.traj import mid_captures

    calls: list[int] = []

    def both(tr: Any, first: int, prep: Any) -> int:
        plain = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3,
                           store_max_indices=0)
        state = prep.recon.copy()
        state.visibility = plain
        twin_tr = copy.deepcopy(tr)
        twin = SimpleNamespace(params=prep.params, recon=state, c_ref=prep.c_ref)
        want = mid_captures(twin_tr, first, twin, batch=False)
        got = mid_captures(tr, first, prep)
        assert got == want
        assert len(tr.captures) == len(twin_tr.captures)
        for a, b in zip(tr.captures, twin_tr.captures, strict=True):
            assert a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2:] == b[2:]
        assert np.array_equal(prep.recon._h, state._h)
        assert np.array_equal(prep.recon._seen, state._seen)
        calls.append(got)
        return got

    monkeypatch.setattr(legs, "mid_captures", both)
    p = PlannerParams()
    q = p.model_copy(update={
        "search": p.search.model_copy(update={"max_expansions_total": 60}),
        "allocation": p.allocation.model_copy(update={"iterations": 30})})
    launch = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
    plan_mission(box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),)), q, 2, launch, 5)
    assert calls and sum(calls) > 0
