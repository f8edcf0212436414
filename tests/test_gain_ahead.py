"""The search's contributions computed in a worker thread (``SearchParams.gain_threads`` 2,
planner.search.gain_ahead) against their simple twin, the serial ``ContributionCache``:

- the contributions (and the sample indices kept for the invalidation) the worker and the calling
  thread compute for batches of candidates are the serial cache's, bit for bit, on states with
  any number of committed views (hypothesis);
- ``Visibility.view_set`` and ``prefetch`` hammered from two threads, with a cache so small that
  it evicts all the time, give the sets of a store-less ``Visibility`` and keep its caches
  consistent (what its lock protects);
- a plan is the same for 1 and 2 gain threads (byte-identical vehicles).
"""

from __future__ import annotations

import functools
import json
import sys
import threading
from typing import Any

import numpy as np
import pytest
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
    ahead.close()
    assert set(ahead_cache._c_cache) == set(asked)
    for c in asked:
        got_c, got_idx = ahead_cache._c_cache[c]
        assert np.array_equal(got_c, serial.contributions(c))
        assert got_idx is not None
        assert np.array_equal(got_idx, serial._c_cache[c][1])
        assert np.array_equal(ahead_cache.contributions(c), got_c)  # served from the cache
    assert ahead_cache.n_queries == len(set(asked))


def test_view_set_and_prefetch_hammered_from_two_threads_keep_the_caches_consistent() -> None:
    """What ``Visibility._lock`` protects, under two threads that mix ``view_set`` and
    ``prefetch`` on few positions with a 3-entry LRU (evictions all the time) and a thread
    switch every microsecond (``sys.setswitchinterval``): every set returned is the fresh one,
    the LRU keeps its bound and its keys, and the remembered store's size count is the sum of
    what it holds. Without the lock this fails on every run tried (3 of 3): the count, since two
    threads that both miss a position ray-cast it and both count it. A ``move_to_end`` of a key
    the other thread evicted (a KeyError) is possible too but was not seen; a race that needs a
    switch inside one C call of an OrderedDict cannot be reached from Python at all."""
    prep = _prep()
    rng = np.random.default_rng(11)
    pos = prep.candidates[rng.choice(len(prep.candidates), 24, replace=False)]
    shared = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3)
    plain = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3,
                       store_max_indices=0)
    want = {Visibility._key(p): plain.view_set(p).indices for p in pos}
    bad: list[str] = []
    errors: list[BaseException] = []
    start = threading.Barrier(2)

    def work(t: int) -> None:
        order = np.random.default_rng(t).permutation(np.repeat(np.arange(len(pos)), 8))
        try:
            start.wait()
            for n, i in enumerate(order):
                if n % 7 == t:
                    shared.prefetch(pos[[i, (i + 1) % len(pos), (i + 5) % len(pos)]])
                got = shared.view_set(pos[i]).indices
                if not np.array_equal(got, want[Visibility._key(pos[i])]):
                    bad.append(f"thread {t}: position {i}")
        except BaseException as e:  # reported below
            errors.append(e)

    interval = sys.getswitchinterval()
    sys.setswitchinterval(1e-6)
    try:
        threads = [threading.Thread(target=work, args=(t,)) for t in (0, 1)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    finally:
        sys.setswitchinterval(interval)
    assert not errors and not bad
    assert len(shared._lru) <= shared.cache_size
    for key, vs in shared._lru.items():
        assert key == Visibility._key(vs.pos_enu)
        assert np.array_equal(vs.indices, want[key])
    assert shared._exact_indices == sum(v.size for v in shared._exact.values())
    assert len(shared._exact) == len(pos)  # every position ray-cast, and kept, once
    assert sum(w.size for w in want.values()) > 0


@pytest.mark.parametrize("when", ["ahead", "after_check"])
def test_a_plan_is_the_same_for_one_and_two_gain_threads(when: str) -> None:
    from planner.io import plan_to_json
    from planner.mission import plan_mission

    launch = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
    plans = []
    for threads in (1, 2):
        p = _params(threads)
        q = p.model_copy(update={
            "search": p.search.model_copy(update={"max_expansions_total": 60,
                                                  "gain_when": when}),
            "allocation": p.allocation.model_copy(update={"iterations": 30})})
        scene = box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))
        plans.append(json.loads(plan_to_json(plan_mission(scene, q, 2, launch, 5))))
    assert sum(len(v["captures"]) for v in plans[0]["vehicles"]) > 0
    assert plans[0]["vehicles"] == plans[1]["vehicles"]
