"""The neighbours' contributions computed in a thread while the search checks their moves
(``SearchParams.gain_threads`` 2; off by default since 2026-12-25, when one thread measured faster:
the field's comment; planner.search.hybrid_astar).

An expansion of the hybrid-A* search finds up to ``neighbours_k`` candidates, checks the moves to
them (``_safe_moves``: time fits, clearance and separation) and then asks the ReconState for the
contributions of the safe ones (a ray cast of their visibility and the pair terms of eq. 1-4,
``ContributionCache.compute``). The two do not depend on each other: the state is held fixed
during a search (the planner commits a search's views after it), and a candidate's contribution
is a function of that state and the candidate only. So with ``gain_threads`` 2 the
contributions of every neighbour not cached yet are computed in a worker thread while the
calling thread checks the moves, and cached when both are done: numpy's loops and embree's
ray casts release the GIL, so the two cores of a machine share an expansion's work. Every
value is the one the serial search computes (``ContributionCache.compute`` is what
``contributions`` calls, and a visibility set is the same from a batch or alone), so the plan
is the same (tested: ``tests/test_plan_identical.py``); the cost is the contributions of the
neighbours whose moves turn out unsafe, computed for nothing (they stay cached, exactly as if
computed later: ``ContributionCache.invalidate`` drops them on the same rule).

The worker first ray-casts the batch's visibility (one ``Visibility.prefetch``), then computes
the candidates one by one; once the calling thread has checked the moves it takes the
candidates left over from the same list (``collect``), and ray-casts the batch itself if the
worker has not started it yet (a loaded machine), so neither thread waits while the other
could work. A candidate's result goes to its own slot, so which thread computed it does not matter.
``ReconState.query`` only reads the state, and ``Visibility`` locks its caches. The calling
thread must not change the ReconState while a task runs: ``collect`` is called before the
search's results are used.

The worker thread (named ``search-gains``) starts with the first batch submitted and lives until
``close``: the owner of the PathSearch closes it when its planning call ends, also on an error
(``PathSearch.close``; planner.mission.outer_loop.plan_mission, planner.mission.replan.replan).
A closed GainsAhead starts a new thread when it is given a batch again (a re-planner's prepared
scene serves many calls).

The GIL: most of an expansion's numpy calls are on small arrays and hold it, so the two threads
take turns more than they run side by side, and a thread that asks for the GIL waits up to the
interpreter's switch interval (5 ms by default) before the holder is made to drop it; an
expansion's safe-move check takes about that long, so the worker often got to its batch only
after the calling thread had ray-cast it itself. While a worker thread lives the switch interval
is ``SearchParams.gain_switch_interval_s`` (``_SwitchInterval``: process-wide, counted, so
overlapping GainsAhead restore the value the first one found when the last one closes). Which
thread computes what never changes a value, so the plan is the same.
"""

from __future__ import annotations

import itertools
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor

from planner.arrays import FloatArray, IntArray
from planner.search.contributions import ContributionCache

_Result = tuple[int, FloatArray, IntArray | None]


class _SwitchInterval:
    """The interpreter's thread switch interval while at least one holder is in: the first
    ``enter`` saves the value in force and sets the holder's, the last ``leave`` restores the
    saved one (a later holder's own value is set too; the last set wins while they overlap)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holders = 0
        self._saved_s = 0.0

    def enter(self, interval_s: float) -> None:
        with self._lock:
            if self._holders == 0:
                self._saved_s = sys.getswitchinterval()
            self._holders += 1
            sys.setswitchinterval(interval_s)

    def leave(self) -> None:
        with self._lock:
            self._holders -= 1
            if self._holders == 0:
                sys.setswitchinterval(self._saved_s)


_SWITCH = _SwitchInterval()


class _Batch:
    """The candidates of one submission, the next one to take, and a slot per result."""

    def __init__(self, cands: list[int]) -> None:
        self.cands = cands
        self.out: list[_Result | None] = [None] * len(cands)
        self.next = itertools.count()  # next() is atomic under the GIL: each index once
        self.claimed = threading.Lock()  # taken by the thread that ray-casts the batch
        self.ray_cast = threading.Event()


class GainsAhead:
    """Contributions of a batch of candidates in one worker thread (see the module docstring).
    ``gains.sp.gain_threads`` < 2: ``submit`` computes nothing ahead (the serial search)."""

    def __init__(self, gains: ContributionCache) -> None:
        self.gains = gains
        self._pool: ThreadPoolExecutor | None = None
        self._switch_set = False  # this GainsAhead holds _SWITCH (while its worker lives)
        self._pending: list[tuple[_Batch, Future[None]]] = []

    @property
    def on(self) -> bool:
        return self.gains.sp.gain_threads >= 2

    @property
    def idle(self) -> bool:
        """No batch submitted and not yet collected or drained: nothing reads the state."""
        return not self._pending

    def submit(self, cands: IntArray) -> None:
        """Start computing the contributions of those of ``cands`` not cached (after the
        batches already submitted: one worker)."""
        if not self.on:
            return
        todo = self.gains.uncached(cands)
        if not todo:
            return
        if self._pool is None:
            interval_s = self.gains.sp.gain_switch_interval_s
            if interval_s is not None:
                _SWITCH.enter(interval_s)
                self._switch_set = True
            self._pool = ThreadPoolExecutor(1, thread_name_prefix="search-gains")
        batch = _Batch(todo)
        self._pending.append((batch, self._pool.submit(self._run, batch)))

    def _run(self, batch: _Batch) -> None:
        self._ray_cast(batch)
        self._take(batch)

    def _ray_cast(self, batch: _Batch) -> None:
        """Ray-cast the batch's visibility, in whichever thread comes first (the other waits
        until it is done): the calling thread does it itself when the worker has not started."""
        if batch.claimed.acquire(blocking=False):
            try:
                self.gains.prefetch_positions(batch.cands)
            finally:
                batch.ray_cast.set()
        else:
            batch.ray_cast.wait()

    def _take(self, batch: _Batch) -> None:
        """Compute the batch's candidates not taken yet, one at a time."""
        for i in batch.next:
            if i >= len(batch.cands):
                return
            c = batch.cands[i]
            batch.out[i] = (c, *self.gains.compute(c))

    def drain(self) -> None:
        """Wait for every submitted batch and drop its results (errors included): called when
        a search ends, so that no batch reads the state after it (a search that raised before
        its ``collect``)."""
        pending, self._pending = self._pending, []
        for _, f in pending:
            f.exception()

    def close(self) -> None:
        """Wait for every submitted batch (dropping its results, as ``drain``) and end the
        worker thread: no thread of this GainsAhead is alive after it. Idempotent."""
        self.drain()
        pool, self._pool = self._pool, None
        if pool is not None:
            pool.shutdown(wait=True)
        if self._switch_set:
            self._switch_set = False
            _SWITCH.leave()

    def collect(self) -> None:
        """Help with, then wait for, every submitted batch and cache its results (re-raises a
        task's error)."""
        while self._pending:  # a batch stays pending until done (``drain`` after an error)
            batch, f = self._pending[0]
            self._ray_cast(batch)
            self._take(batch)
            f.result()
            self._pending.pop(0)
            self.gains.store([r for r in batch.out if r is not None])
