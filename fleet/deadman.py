"""Dead-man: a watchdog thread that holds every vehicle when the event loop stalls.

MAVSDK re-sends the last offboard setpoint (velocity and acceleration feed-forward included) at
20 Hz from its own thread, so a stalled Python event loop does not trigger PX4's offboard-loss
failsafe: the vehicle keeps flying on the frozen setpoint. The setpoint loop calls ``beat()`` every
tick; this thread (independent of asyncio) checks every ``poll_s`` and, when no beat came
for ``stall_s``, commands Hold on every vehicle at once, each from its own thread, through
MAVSDK's synchronous plugins (``Offboard.stop`` ends the re-sent stream and switches to Hold,
``Action.hold`` confirms it). Worst case from stall start to the Hold commands:
``stall_s + poll_s``.

After tripping the watchdog stays tripped until ``reset()``; the loop must not send setpoints
while ``tripped`` (it would restart MAVSDK's stream).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

log = logging.getLogger(__name__)


class Holdable(Protocol):
    id: str

    def emergency_hold_blocking(self) -> str: ...


class DeadMan:
    def __init__(self, vehicles: Sequence[Holdable], stall_s: float = 0.5, poll_s: float = 0.05,
                 on_trip: Callable[[float, dict[str, str]], None] | None = None,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.vehicles = list(vehicles)
        self.stall_s = stall_s
        self.poll_s = poll_s
        self.on_trip = on_trip  # called from the watchdog thread
        self._now = time_fn
        self._last_beat = time_fn()
        self._armed = False
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.tripped = False
        self.trip_stall_start_s: float | None = None
        self.trip_commanded_s: float | None = None
        self.results: dict[str, str] = {}
        self._lock = threading.Lock()

    def beat(self) -> None:
        self._last_beat = self._now()

    def arm(self) -> None:
        """Start watching (the vehicles are flying on setpoints)."""
        self._last_beat = self._now()
        self._armed = True

    def disarm(self) -> None:
        self._armed = False

    def reset(self) -> None:
        with self._lock:
            self.tripped = False
            self.trip_stall_start_s = self.trip_commanded_s = None
            self._last_beat = self._now()

    def start(self) -> None:
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="deadman", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self) -> DeadMan:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _run(self) -> None:
        while not self._stop.wait(self.poll_s):
            if not self._armed or self.tripped:
                continue
            last = self._last_beat
            if self._now() - last > self.stall_s:
                self._trip(last)

    def _trip(self, last_beat_s: float) -> None:
        with self._lock:
            if self.tripped:
                return
            self.tripped = True
            self.trip_stall_start_s = last_beat_s
        log.warning("event loop stalled for %.2f s: commanding Hold on every vehicle",
                    self._now() - last_beat_s)
        results: dict[str, str] = {}

        def hold(v: Holdable) -> None:
            try:
                results[v.id] = v.emergency_hold_blocking()
            except Exception as err:  # the thread must survive anything
                results[v.id] = f"failed: {err}"

        threads = [threading.Thread(target=hold, args=(v,), name=f"deadman-{v.id}", daemon=True)
                   for v in self.vehicles]
        self.trip_commanded_s = self._now()
        for t in threads:
            t.start()
        for t in threads:
            t.join(timeout=3.0)
        self.results = results
        log.warning("dead-man hold results: %s", results)
        if self.on_trip is not None:
            try:
                self.on_trip(last_beat_s, results)
            except Exception:
                log.exception("dead-man on_trip callback failed")
