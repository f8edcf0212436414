"""The setpoint stream's own thread: ``Clock.run_ticks`` off the event loop.

``TickThread(clock, rate_hz, on_tick)`` calls ``on_tick(tick)`` at the clock's absolute
deadlines from a daemon thread between ``start()`` and ``stop()``; the tick statistics are the
clock's ``stats``. Why a thread (measured): see the docstring of fleet.stream.clock.

While it runs, ``sys.setswitchinterval`` is ``switch_interval_s`` (None: left alone): the longest
a thread that wants the GIL waits before CPython makes the holder drop it. The default 5 ms is
what a tick that wakes while the event loop (or a MAVSDK callback thread) runs Python would wait;
the previous interval is restored by ``stop()``. The setting is process-wide, so the event loop's
own waits for the GIL get shorter too (the daemon sets 1 ms for that reason,
daemon.service.service).

``sched_policy`` ("normal", "fifo", "rr"; fleet.stream.thread_priority) is applied by the thread
to itself before its first tick (``sched_priority``: the real-time priority, ``sched_fallback_nice``
the nice value tried when real time is refused); ``priority_applied`` says what it got. With
``sched_others`` (and a real-time policy) every other thread of the process runs at SCHED_RR one
below it from ``start()`` to ``stop()`` (``raise_other_threads``): a GIL holder is then not
preempted by other processes while the real-time setpoint thread waits for it.

``stop()`` sets the stop flag and joins the thread: once it returns no tick is running and none
starts (``Clock.run_ticks`` looks at the flag after every sleep), so a caller that stops the
stream before commanding Hold or Land knows nothing is sent after it.
"""

from __future__ import annotations

import logging
import sys
import threading
from collections.abc import Callable

from fleet.stream.clock import Clock, Tick
from fleet.stream.thread_priority import (
    SchedPolicy,
    raise_other_threads,
    raise_thread_priority,
    restore_other_threads,
)

log = logging.getLogger(__name__)
JOIN_PERIODS = 4.0  # stop() waits this many tick periods (+ the last tick's work) for the thread


class TickThread:
    """``on_tick`` at ``rate_hz`` on a thread of its own (see the module docstring)."""

    def __init__(self, clock: Clock, rate_hz: float, on_tick: Callable[[Tick], float | None],
                 late_tick_s: float = 0.005, switch_interval_s: float | None = None,
                 name: str = "setpoints",
                 prepare: Callable[[float], None] | None = None,
                 send_first: Callable[[float, float], float | None] | None = None,
                 sched_policy: SchedPolicy = "normal", sched_priority: int = 10,
                 sched_fallback_nice: int | None = None, sched_others: bool = False) -> None:
        if switch_interval_s is not None and switch_interval_s <= 0:
            raise ValueError(f"switch interval must be positive, got {switch_interval_s}")
        self.clock = clock
        self.rate_hz = rate_hz
        self.on_tick = on_tick
        self.late_tick_s = late_tick_s
        self.switch_interval_s = switch_interval_s
        self.name = name
        self.prepare = prepare
        self.send_first = send_first  # Clock.run_ticks: right after each wake-up
        self.sched = (sched_policy, sched_priority, sched_fallback_nice)
        self.priority_applied: str | None = None  # what the thread got (raise_thread_priority)
        self.sched_others = sched_others and sched_policy != "normal"
        if self.sched_others and sched_priority < 2:
            raise ValueError("sched_others needs a real-time priority of at least 2")
        self.others_raised = 0  # threads raise_other_threads changed at start()
        self.t0_s: float | None = None  # the first deadline (the phase of all the others)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._saved_interval_s: float | None = None
        self.failed: BaseException | None = None  # what ended the thread, if not stop()

    @property
    def running(self) -> bool:
        return self._thread is not None and self._thread.is_alive()

    def start(self) -> None:
        if self._thread is not None:
            return
        if self.switch_interval_s is not None:
            self._saved_interval_s = sys.getswitchinterval()
            sys.setswitchinterval(self.switch_interval_s)
        self._stop.clear()
        self.t0_s = self.clock.now_s()
        self._thread = threading.Thread(target=self._run, name=self.name, daemon=True)
        self._thread.start()
        if self.sched_others and self._thread.native_id is not None:
            self.others_raised = len(raise_other_threads(self.sched[1] - 1,
                                                         {self._thread.native_id}))
        log.debug("%s thread started at %.0f Hz (switch interval %s s)", self.name,
                  self.rate_hz, self.switch_interval_s)

    def _run(self) -> None:
        try:
            self.priority_applied = raise_thread_priority(*self.sched)
            self.clock.run_ticks(self.rate_hz, self.on_tick, self._stop, self.late_tick_s,
                                 self.prepare, self.t0_s, self.send_first)
        except BaseException as err:  # the owner sees it in ``failed`` (and the log)
            self.failed = err
            log.exception("%s thread failed", self.name)

    def stop(self) -> None:
        """No tick runs or starts once this returns (idempotent)."""
        self._stop.set()
        t, self._thread = self._thread, None
        if t is not None and t is not threading.current_thread():
            t.join(timeout=JOIN_PERIODS / self.rate_hz + 1.0)
            if t.is_alive():
                log.warning("%s thread still running after stop()", self.name)
        if self.sched_others:
            restore_other_threads(self.sched[1] - 1, set())
        if self._saved_interval_s is not None:
            sys.setswitchinterval(self._saved_interval_s)
            self._saved_interval_s = None
