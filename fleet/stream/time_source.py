"""The injectable time source of the mission clock, its ticks, monitors and simulator.

``TimeSource`` is the protocol (monotonic ``now``, ``sleep_until`` from a coroutine,
``sleep_until_blocking`` from a thread); ``MonotonicTime`` is the real one for flight
(``time.monotonic``, the clock of asyncio's loop), ``FakeTime`` virtual time for tests that
advances instantly when slept on (from a coroutine or a thread). ``VirtualTime``
(fleet.stream.virtual_time) is the one a whole loop runs on.
"""

from __future__ import annotations

import asyncio
import time
from typing import Protocol


class TimeSource(Protocol):
    def now(self) -> float:
        """Monotonic seconds."""
        ...

    async def sleep_until(self, t_s: float) -> None:
        """Return at or after monotonic time ``t_s``."""
        ...

    def sleep_until_blocking(self, t_s: float) -> None:
        """The same, blocking the calling thread (not the event loop's)."""
        ...


class MonotonicTime:
    """``time.monotonic`` and ``asyncio.sleep`` (asyncio's loop clock is ``time.monotonic``)."""

    def now(self) -> float:
        return time.monotonic()

    async def sleep_until(self, t_s: float) -> None:
        delay = t_s - time.monotonic()
        if delay > 0:
            await asyncio.sleep(delay)
        else:
            await asyncio.sleep(0)

    def sleep_until_blocking(self, t_s: float) -> None:
        delay = t_s - time.monotonic()
        if delay > 0:
            time.sleep(delay)  # clock_nanosleep, as bench/bench_timer.py's bare timer


class FakeTime:
    """Virtual time for tests: ``sleep_until`` jumps the time forward (plus optional lateness)."""

    def __init__(self, start_s: float = 1000.0) -> None:
        self.t_s = start_s
        self.extra_delay_s = 0.0  # added to the next sleep only: simulates a late wake-up

    def now(self) -> float:
        return self.t_s

    def advance(self, dt_s: float) -> None:
        self.t_s += dt_s

    async def sleep_until(self, t_s: float) -> None:
        self._jump(t_s)
        await asyncio.sleep(0)

    def sleep_until_blocking(self, t_s: float) -> None:
        self._jump(t_s)

    def _jump(self, t_s: float) -> None:
        self.t_s = max(self.t_s, t_s) + self.extra_delay_s
        self.extra_delay_s = 0.0
