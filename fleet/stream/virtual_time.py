"""Virtual time: a ``TimeSource`` and the asyncio event loop that runs on it.

The fleet code waits in two ways: through its ``TimeSource`` (the setpoint ticks, the
simulator's steps) and through asyncio itself (``asyncio.sleep``, ``wait_for`` timeouts, the
monitor period). Both must read the same clock, so virtual time is the event loop's own clock:
``VirtualTimeLoop.time()`` is ``VirtualTime.now()``, and when the loop has nothing ready to run
it does not block until its next timer, it moves virtual time to that timer at once. A mission of
minutes runs in the CPU time its work takes, and virtual time never moves while the loop works:
a loaded machine makes a virtual-time run slower, never different (nothing is late, the
dead-man never sees a stall that was not injected).

Rules that follow from it:
- only what runs on the loop may take part: a blocking call in a thread (``to_thread``) is not
  waited for by virtual time (the loop's timers race ahead while the thread works), so the
  in-process fleet (fleet.sim.inprocess) has no threads;
- with no timer at all the loop waits for real I/O (another thread's ``call_soon_threadsafe``),
  like the normal loop;
- ``stall(dt_s)`` moves virtual time forward without yielding: the injected event-loop stall of
  the dead-man scenarios (the loop "was blocked" for ``dt_s``).

``run_virtual(main, vt)`` runs a coroutine on a fresh ``VirtualTimeLoop`` (like ``asyncio.run``).
"""

from __future__ import annotations

import asyncio
import math
import selectors
import threading
from collections.abc import Coroutine
from typing import Any, TypeVar

T = TypeVar("T")
#: virtual seconds at which a ``VirtualTime`` starts (away from 0, like a monotonic clock)
VIRTUAL_EPOCH_S = 1000.0


class VirtualTime:
    """A ``fleet.stream.clock.TimeSource`` whose time moves only when its loop is idle (or on
    ``stall``). ``now()`` may be read from any thread."""

    virtual = True

    def __init__(self, start_s: float = VIRTUAL_EPOCH_S) -> None:
        self.t_s = start_s
        self.stalled_s = 0.0  # virtual seconds injected by ``stall`` in all
        self._moved = threading.Condition()

    def now(self) -> float:
        return self.t_s

    async def sleep_until(self, t_s: float) -> None:
        """On a ``VirtualTimeLoop`` over this time: returns at virtual time ``t_s``."""
        await asyncio.sleep(max(0.0, t_s - self.t_s))

    def sleep_until_blocking(self, t_s: float) -> None:
        """Blocks the calling thread until the loop has moved virtual time to ``t_s``. The
        loop does not wait for the thread (module docstring): missions in virtual time stream
        their setpoints from the loop (``FleetMission`` picks that itself)."""
        with self._moved:
            self._moved.wait_for(lambda: self.t_s >= t_s)

    def advance_to(self, t_s: float) -> None:
        if t_s > self.t_s:
            with self._moved:
                self.t_s = t_s
                self._moved.notify_all()

    def stall(self, dt_s: float) -> None:
        """The event loop is blocked for ``dt_s`` virtual seconds (call it from the loop)."""
        if dt_s < 0:
            raise ValueError(f"a stall lasts >= 0 s, got {dt_s}")
        self.stalled_s += dt_s
        self.advance_to(self.t_s + dt_s)


class _IdleAdvancingSelector(selectors.BaseSelector):
    """The real selector, asked without blocking; an idle loop moves virtual time instead.

    Reads the loop's ready queue and timer heap (``_ready``, ``_scheduled``: CPython's
    ``BaseEventLoop`` since 3.4): virtual time stands still while callbacks are ready, and
    jumps to just past the earliest timer when none are. The loop's clock resolution is 0, so
    a timer is due only once virtual time has passed it (with asyncio's 1 ns resolution a wait
    shorter than that would be "due" forever without the clock reaching it).
    """

    def __init__(self, vt: VirtualTime) -> None:
        self._real = selectors.DefaultSelector()
        self._vt = vt
        self.loop: Any = None  # set by VirtualTimeLoop

    def register(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.register(fileobj, events, data)

    def unregister(self, fileobj: Any) -> selectors.SelectorKey:
        return self._real.unregister(fileobj)

    def modify(self, fileobj: Any, events: int, data: Any = None) -> selectors.SelectorKey:
        return self._real.modify(fileobj, events, data)

    def select(self, timeout: float | None = None
               ) -> list[tuple[selectors.SelectorKey, int]]:
        ready = self._real.select(0)
        loop = self.loop
        if ready or loop is None or loop._ready:
            return ready  # I/O or callbacks to run: time stands still
        timers = [h for h in loop._scheduled if not h.cancelled()]
        if not timers:  # no timer: only another thread can wake the loop
            return self._real.select(timeout)
        when = min(h.when() for h in timers)
        self._vt.advance_to(math.nextafter(when, math.inf))
        return []

    def close(self) -> None:
        self._real.close()

    def get_map(self) -> Any:
        return self._real.get_map()


class VirtualTimeLoop(asyncio.SelectorEventLoop):
    """An asyncio loop whose clock is ``vt`` (see the module docstring)."""

    def __init__(self, vt: VirtualTime) -> None:
        self.virtual_time = vt
        selector = _IdleAdvancingSelector(vt)
        super().__init__(selector)
        selector.loop = self
        self._clock_resolution = 0.0

    def time(self) -> float:
        return self.virtual_time.t_s


def run_virtual(main: Coroutine[Any, Any, T], vt: VirtualTime) -> T:
    """Run ``main`` to completion on a new ``VirtualTimeLoop`` over ``vt`` and close it."""
    with asyncio.Runner(loop_factory=lambda: VirtualTimeLoop(vt)) as runner:
        return runner.run(main)
