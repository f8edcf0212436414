"""Dead-man: a watchdog thread that holds every vehicle when the event loop stalls.

What protects the fleet from a stalled or frozen ground process (measured on the simulated fleet,
see bench/ and the report of issue 10.4):
- the whole process frozen (SIGSTOP, swapped out, killed) or the GIL held by a C call: nothing
  goes on the wire, MAVSDK's 20 Hz re-send included, so PX4's own offboard-loss failsafe fires
  ``COM_OF_LOSS_T`` after the last setpoint (set by the preflight, ``FlightTolerances.
  offboard_loss_timeout_s``) and switches to ``COM_OBL_RC_ACT`` = 5 Hold, which stays latched
  when the setpoints come back (PX4 clears a Hold failsafe only on a mode change);
- only the event loop stalled (a blocking call on it, the GIL free): MAVSDK keeps re-sending the
  last setpoint (velocity and acceleration feed-forward included) from its own thread, so PX4 sees
  no loss; this thread then commands Hold on every vehicle at once, each from its own thread,
  through MAVSDK's synchronous plugins (``Offboard.stop`` ends the re-sent stream and switches to
  Hold, ``Action.hold`` confirms it). Worst case from stall start to the Hold commands:
  ``stall_s + poll_s``.
- either way, once the loop runs again its first ``beat()`` (or ``check()`` from another loop)
  sees the gap and trips before anything else is sent, so a loop that wakes up after a freeze
  never streams a setpoint computed from the time it missed.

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
        self.on_trip = on_trip  # called from the watchdog thread once the Hold commands ran
        self._now = time_fn
        self._last_beat = time_fn()
        self._armed = False
        self._stop = threading.Event()
        self._wake = threading.Event()
        self._thread: threading.Thread | None = None
        self.tripped = False
        self._holds_pending = False
        self.trip_stall_start_s: float | None = None
        self.trip_commanded_s: float | None = None
        self.results: dict[str, str] = {}
        self._lock = threading.Lock()

    @property
    def armed(self) -> bool:
        return self._armed

    def check(self) -> bool:
        """True when tripped; trips now if armed and no beat came for ``stall_s``."""
        with self._lock:
            if self._armed and not self.tripped and self._now() - self._last_beat > self.stall_s:
                self._trip_locked(self._last_beat)
            return self.tripped

    def beat(self) -> bool:
        """The setpoint loop's tick: False when tripped (now, after a gap, or before)."""
        with self._lock:
            now = self._now()
            if self._armed and not self.tripped and now - self._last_beat > self.stall_s:
                self._trip_locked(self._last_beat)
            self._last_beat = now
            return not self.tripped

    def arm(self) -> None:
        """Start watching (the vehicles are flying on setpoints)."""
        with self._lock:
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
            self._stop.clear()
            self._thread = threading.Thread(target=self._run, name="deadman", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
            self._thread = None

    def __enter__(self) -> DeadMan:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _trip_locked(self, last_beat_s: float) -> None:
        self.tripped = True
        self._holds_pending = True
        self.trip_stall_start_s = last_beat_s
        log.warning("event loop stalled for %.2f s: commanding Hold on every vehicle",
                    self._now() - last_beat_s)
        self._wake.set()

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self.poll_s)
            self._wake.clear()
            if self._stop.is_set():
                return
            self.check()
            with self._lock:
                pending, self._holds_pending = self._holds_pending, False
                stall_start = self.trip_stall_start_s
            if pending and stall_start is not None:
                self._hold_all(stall_start)

    def _hold_all(self, last_beat_s: float) -> None:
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
