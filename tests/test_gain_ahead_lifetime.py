"""The lifetime and the errors of the search's worker thread (``SearchParams.gain_threads`` 2,
planner.search.gain_ahead), on a real scene, ReconState and Visibility:

- no ``search-gains`` thread outlives ``plan_mission``, neither a plan that ends nor one that
  raises (here: its progress callback raises, as a caller cancelling does), and one was alive
  while it planned; none outlives a ``replan`` on a prepared scene either;
- a fault in the worker's computation of one candidate (a ``Visibility`` that raises for that
  candidate's position) makes ``collect``, and so the search, raise that very error, with no
  batch left reading the state, and ``close`` leaves no thread;
- while a worker lives the interpreter's switch interval is ``gain_switch_interval_s``, and the
  value found before is back once the last overlapping worker has closed.
"""

from __future__ import annotations

import math
import sys
import threading
from typing import Any

import numpy as np
import pytest
from numpy.typing import ArrayLike
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
import planner.search.gain_ahead as gain_ahead
from planner.mission import plan_mission
from planner.params import PlannerParams
from planner.recon import ReconState, Visibility, VisibleSet
from planner.search import ContributionCache, GainsAhead, PathSearch, StartState

_WAIT_S = 120.0  # an upper bound for an event, never a measured duration


def _params(**search: Any) -> PlannerParams:
    p = PlannerParams()
    return p.model_copy(update={
        "search": p.search.model_copy(update={"gain_threads": 2, **search}),
        "allocation": p.allocation.model_copy(update={"iterations": 30})})


def _scene() -> Any:
    return box_scene(18.0, (((0.0, 0.0), (8.0, 8.0, 8.0)),))


def _gain_threads() -> set[threading.Thread]:
    return {t for t in threading.enumerate() if t.name.startswith("search-gains")}


class _Cancelled(Exception):
    pass


class _Fault(Exception):
    pass


class _FaultyVisibility(Visibility):
    """A real Visibility whose ``view_set`` raises ``_Fault`` for one position (set ``fault``),
    after noting the thread and setting ``hit``."""

    fault: tuple[int, int, int] | None = None

    def __init__(self, *a: Any, **k: Any) -> None:
        super().__init__(*a, **k)
        self.hit = threading.Event()
        self.hit_in: list[str] = []
        self.asked: list[tuple[int, int, int]] = []

    def view_set(self, pos: ArrayLike) -> VisibleSet:
        key = self._key(np.asarray(pos, dtype=np.float64))
        self.asked.append(key)
        if key == self.fault:
            self.hit_in.append(threading.current_thread().name)
            self.hit.set()
            raise _Fault(f"injected fault at {key}")
        return super().view_set(pos)


def _faulty(prep: Any) -> tuple[_FaultyVisibility, ReconState]:
    vis = _FaultyVisibility(prep.scene.mesh, prep.samples, prep.camera)
    return vis, ReconState(prep.samples, prep.camera, vis, prep.params.recon)


def test_no_search_thread_outlives_a_plan_that_ends_or_raises() -> None:
    launch = np.array([[-15.0, -15.0, 0.0], [15.0, -15.0, 0.0]])
    before = _gain_threads()
    during: list[int] = []

    def watch(_: dict[str, Any]) -> None:
        during.append(len(_gain_threads() - before))

    plan = plan_mission(_scene(), _params(max_expansions_total=60), 2, launch, 5, watch)
    assert sum(len(v.captures) for v in plan.vehicles) > 0
    assert max(during) == 1  # the plan's worker was alive while it planned
    assert not _gain_threads() - before

    def cancel(_: dict[str, Any]) -> None:
        if _gain_threads() - before:  # once the worker runs: the plan raises mid-search-loop
            raise _Cancelled

    with pytest.raises(_Cancelled):
        plan_mission(_scene(), _params(max_expansions_total=60), 2, launch, 5, cancel)
    assert not _gain_threads() - before


def test_a_fault_in_the_worker_is_the_collected_error_and_nothing_stays_running() -> None:
    prep = mission_prep.prepare(_scene(), _params())
    vis, recon = _faulty(prep)
    yaw, _ = prep.camera.directions()
    ahead = GainsAhead(ContributionCache(prep.candidates, recon, yaw, prep.params))
    before = _gain_threads()
    vis.fault = Visibility._key(prep.candidates[7])
    ahead.submit(np.array([7]))  # one candidate: no batch ray cast, the worker computes it
    assert vis.hit.wait(_WAIT_S)  # before collect: only the worker can have computed it
    assert vis.hit_in == [n for n in vis.hit_in if n.startswith("search-gains")] != []
    with pytest.raises(_Fault, match="injected fault"):
        ahead.collect()
    ahead.close()
    assert ahead.idle and not _gain_threads() - before
    ahead.submit(np.array([3, 8]))  # closed, then given work again: a new worker
    ahead.collect()
    assert ahead.gains.uncached(np.array([3, 8])) == []
    ahead.close()
    assert not _gain_threads() - before


def test_a_search_whose_worker_raises_raises_it_with_nothing_running() -> None:
    prep = mission_prep.prepare(_scene(), _params())
    at = prep.candidates[int(np.flatnonzero(prep.search.usable)[0])]
    start = StartState(pos=at.copy(), vel=np.zeros(3), acc=np.zeros(3), t_s=0.0)
    task = np.array([8.0, 8.0])
    before = _gain_threads()

    def path_search(recon: ReconState) -> PathSearch:
        return PathSearch(prep.candidates, prep.space.clearance_m,
                          float(prep.space.error_bound_m), recon, *prep.camera.directions(),
                          prep.params, prep.search.d_ext, prep.search.r_neib, prep.c_ref)

    vis, recon = _faulty(prep)
    with path_search(recon) as clean:  # which candidates the first expansion asks about
        assert clean.search(start, task, [], []).steps
    first = list(dict.fromkeys(vis.asked))
    assert first
    vis2, recon2 = _faulty(prep)
    vis2.fault = first[0]
    with path_search(recon2) as faulty:
        with pytest.raises(_Fault, match="injected fault"):
            faulty.search(start, task, [], [])
        assert vis2.hit.is_set() and faulty.ahead.idle
        n_asked = len(vis2.asked)
    assert len(vis2.asked) == n_asked  # nothing read the state after the search raised
    assert not _gain_threads() - before


def test_no_search_thread_outlives_a_replan() -> None:
    from replan_helpers import REPLAN, box_plan, box_prep, drop_inputs

    from planner.mission.replan import replan

    plan, prep = box_plan(), box_prep()
    done, states, kos = drop_inputs(plan, "uav2", 6.0, 10.0)
    prep.search.close()  # a shared prepared scene: no worker left by an earlier test either
    before = _gain_threads()
    res = replan(plan, prep, done, states, 10.0, ["uav2"], kos, REPLAN)
    assert res.expansions > 0 and prep.search.ahead.gains.n_queries > 0
    assert not _gain_threads() - before


def test_the_switch_interval_holds_while_a_worker_lives_and_is_restored(
        monkeypatch: pytest.MonkeyPatch) -> None:
    # a fresh holder count: a search an earlier test in this process left open (its worker
    # alive) holds the process-wide one, and the interval is then rightly not restored here
    monkeypatch.setattr(gain_ahead, "_SWITCH", gain_ahead._SwitchInterval())
    prep = mission_prep.prepare(_scene(), _params())
    yaw, _ = prep.camera.directions()
    saved = sys.getswitchinterval()
    try:
        sys.setswitchinterval(0.004)
        set_s = prep.params.search.gain_switch_interval_s
        assert set_s is not None and set_s != 0.004
        a = GainsAhead(ContributionCache(prep.candidates, prep.recon, yaw, prep.params))
        b = GainsAhead(ContributionCache(prep.candidates, prep.recon, yaw, prep.params))
        a.submit(np.array([3, 8]))
        assert math.isclose(sys.getswitchinterval(), set_s, rel_tol=1e-6)
        b.submit(np.array([4]))
        a.collect()
        a.close()  # b's worker still lives: the interval stays
        assert math.isclose(sys.getswitchinterval(), set_s, rel_tol=1e-6)
        b.collect()
        b.close()
        assert math.isclose(sys.getswitchinterval(), 0.004, rel_tol=1e-6)
        b.close()  # idempotent: nothing restored twice
        assert math.isclose(sys.getswitchinterval(), 0.004, rel_tol=1e-6)
        off = prep.params.model_copy(update={"search": prep.params.search.model_copy(
            update={"gain_switch_interval_s": None})})
        c = GainsAhead(ContributionCache(prep.candidates, prep.recon, yaw, off))
        c.submit(np.array([5, 6]))
        assert math.isclose(sys.getswitchinterval(), 0.004, rel_tol=1e-6)
        c.collect()
        c.close()
    finally:
        sys.setswitchinterval(saved)
