"""The search's contributions computed in a worker thread (``SearchParams.gain_threads`` 2,
planner.search.gain_ahead) against their simple twin, the serial ``ContributionCache``:

- the contributions (and the sample indices kept for the invalidation) the worker and the calling
  thread compute for batches of candidates are the serial cache's, bit for bit, on states with
  any number of committed views (hypothesis);
- ``Visibility.view_set`` called from two threads at once, with a cache so small that it evicts
  all the time, gives the sets of a store-less ``Visibility`` in one thread;
- a plan is the same for 1 and 2 gain threads (byte-identical vehicles).
"""

from __future__ import annotations

import functools
import json
import threading
from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.params import PlannerParams
from planner.recon import Visibility
from planner.search import ContributionCache, GainsAhead


def _params(threads: int) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={"search": p.search.model_copy(update={"gain_threads": threads})})


@functools.lru_cache(maxsize=1)
def _prep() -> Any:
    scene = box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)), ((12.0, 9.0), (5.0, 6.0, 7.0))))
    return mission_prep.prepare(scene, _params(2))


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), n_views=st.integers(0, 25),
       batches=st.lists(st.integers(1, 12), min_size=1, max_size=4))
def test_contributions_computed_ahead_are_the_serial_ones(seed: int, n_views: int,
                                                          batches: list[int]) -> None:
    prep = _prep()
    rng = np.random.default_rng(seed)
    state = prep.recon.copy()
    yaw, _ = prep.camera.directions()
    for i in rng.choice(len(prep.candidates), n_views, replace=False):
        state.commit_direction(prep.candidates[i], int(rng.integers(len(yaw))))
    serial = ContributionCache(prep.candidates, state, yaw, _params(1))
    ahead_cache = ContributionCache(prep.candidates, state, yaw, _params(2))
    ahead = GainsAhead(ahead_cache)
    assert ahead.on and not GainsAhead(serial).on
    asked = []
    for size in batches:  # several batches in flight, some candidates in two of them
        batch = rng.choice(len(prep.candidates), size, replace=False)
        asked.extend(int(c) for c in batch)
        ahead.submit(batch)
    ahead.collect()
    assert set(ahead_cache._c_cache) == set(asked)
    for c in asked:
        got_c, got_idx = ahead_cache._c_cache[c]
        assert np.array_equal(got_c, serial.contributions(c))
        assert got_idx is not None
        assert np.array_equal(got_idx, serial._c_cache[c][1])
        assert np.array_equal(ahead_cache.contributions(c), got_c)  # served from the cache
    assert ahead_cache.n_queries == len(set(asked))


def test_view_sets_from_two_threads_are_the_serial_ones() -> None:
    prep = _prep()
    rng = np.random.default_rng(11)
    pos = prep.candidates[rng.choice(len(prep.candidates), 60, replace=False)]
    shared = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3)
    plain = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3,
                       store_max_indices=0)
    want = [plain.view_set(p).indices for p in pos]
    got: dict[tuple[int, int], np.ndarray] = {}
    errors: list[BaseException] = []
    start = threading.Barrier(2)

    def work(t: int) -> None:
        try:
            start.wait()
            for r in range(3):
                for i in (range(len(pos)) if t == 0 else reversed(range(len(pos)))):
                    got[(r * len(pos) + i, t)] = shared.view_set(pos[i]).indices
                shared.prefetch(pos[r::3])
        except BaseException as e:  # reported below
            errors.append(e)

    threads = [threading.Thread(target=work, args=(t,)) for t in (0, 1)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    assert not errors
    assert len(got) == 2 * 3 * len(pos)
    for (k, _), idx in got.items():
        assert np.array_equal(idx, want[k % len(pos)])
    assert sum(w.size for w in want) > 0


def test_a_plan_is_the_same_for_one_and_two_gain_threads() -> None:
    from planner.io import plan_to_json
    from planner.mission import plan_mission

    launch = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
    plans = []
    for threads in (1, 2):
        p = _params(threads)
        q = p.model_copy(update={
            "search": p.search.model_copy(update={"max_expansions_total": 60}),
            "allocation": p.allocation.model_copy(update={"iterations": 30})})
        scene = box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))
        plans.append(json.loads(plan_to_json(plan_mission(scene, q, 2, launch, 5))))
    assert sum(len(v["captures"]) for v in plans[0]["vehicles"]) > 0
    assert plans[0]["vehicles"] == plans[1]["vehicles"]
