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
- short stalls (the loop blocked for less than ``stall_s``, the GIL free): MAVSDK's re-send of
  the last setpoint is a setpoint frozen in time: PX4 flies on with its velocity feed-forward
  while its position loop pulls back towards the frozen position (P ~1/s), so the vehicle
  brakes and falls behind the plan once the loop sends again (measured on PX4 SIH: up to
  +0.31 m of tracking error after a 200 ms stall, more when the machine's own scheduling adds to
  the gap). With a ``bridge`` callback this thread sends fresh setpoints itself (computed for
  the time it runs, from the mission clock's closed form) once the loop missed ``bridge_after_s``
  and until the loop beats again or the stall reaches ``stall_s`` (then the Hold above). The
  bridge runs under the same lock as ``beat()`` and never after a trip, so it cannot restart a
  stream that the Hold ended.
- with the setpoints on a thread of their own (fleet.stream.ticker, the default), that thread
  keeps sending fresh setpoints through a short loop stall by itself: each of its rounds runs
  through ``stream_round``, which trips first if the event loop has not beaten for ``stall_s``
  and sends nothing once tripped (same lock as ``beat()``); rounds sent while the loop is more
  than ``bridge_after_s`` late are counted as bridged rounds, and the thread's own bridge is
  then not used.
- either way, once the loop runs again its first ``beat()`` (or ``check()`` from another loop)
  sees the gap and trips before anything else is sent, so a loop that wakes up after a freeze
  never streams a setpoint computed from the time it missed.

After tripping the watchdog stays tripped until ``reset()``; the loop must not send setpoints
while ``tripped`` (it would restart MAVSDK's stream).

The guarantee, stated once: **no setpoint round sends anything once ``tripped`` is set, until
``reset()``; and a round whose gap since the loop's last beat exceeds ``stall_s`` trips
instead of sending** (then the Hold follows). ``stream_round`` keeps it by running the round
under the dead-man's lock. The setpoint thread's prepared round may skip that lock
(fleet.mission.setpoint_round.PreparedRound.send_whole) and keeps it otherwise: with a
``gate`` (fleet.stream.send_gate, the mission's), a trip and a reset set ``tripped`` and bump
the gate's epoch while holding the gate's lock (inside the dead-man's own lock: the order is
always dead-man lock, then gate lock), and that round holds the gate's lock from its check
(epoch unchanged since it was prepared, ``tripped`` false) to its last send, so it either
sends entirely before the trip or not at all. It takes that path only when ``quiet_at`` its
wake-up time (not armed, or the loop beat within ``stall_s`` and within ``bridge_after_s``
when bridging is on), i.e. when ``stream_round`` would neither trip nor count a bridged round;
otherwise it goes through ``stream_round``. The gap is taken at the wake-up's clock read, a
few microseconds before the send; a stall the round misses that way is caught by the next
round or by this thread's own check ``poll_s`` later, as before.

Time comes from ``time_fn`` (the mission's ``TimeSource``). In virtual time
(fleet.stream.virtual_time) there is no thread (``thread=False``): virtual time does not move
while the loop works, so only an injected stall (``VirtualTime.stall``) is a stall, and it is seen
by the loop's next ``beat()`` / ``check()``, which then commands the Holds itself, in line
(the in-process links' ``emergency_hold_blocking`` does not block).
"""

from __future__ import annotations

import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from typing import Protocol

log = logging.getLogger(__name__)
HOLD_JOIN_S = 3.0  # how long the watchdog waits for each vehicle's Hold commands


class Gate(Protocol):
    """The setpoint thread's send gate (fleet.stream.send_gate.SendGate)."""

    @property
    def lock(self) -> threading.RLock: ...

    def bump(self) -> None: ...


class Holdable(Protocol):
    id: str

    def emergency_hold_blocking(self) -> str: ...


class DeadMan:
    def __init__(self, vehicles: Sequence[Holdable], stall_s: float = 0.5, poll_s: float = 0.05,
                 on_trip: Callable[[float, dict[str, str]], None] | None = None,
                 time_fn: Callable[[], float] = time.monotonic,
                 bridge: Callable[[], None] | None = None, bridge_after_s: float = 0.0,
                 bridge_period_s: float = 0.05, thread: bool = True,
                 gate: Gate | None = None) -> None:
        self.vehicles = list(vehicles)
        self.gate = gate  # a trip and a reset change ``tripped`` under its lock, and bump it
        self.threaded = thread  # False: no watchdog thread, trips are served in line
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
        # short-stall bridge: ``bridge()`` sends every streaming vehicle a fresh setpoint
        self.bridge = bridge if bridge_after_s > 0 else None
        self.bridge_after_s = bridge_after_s
        self.bridge_period_s = bridge_period_s
        self.bridged = 0  # bridge calls in all (figures: bench/bench_fleet.py)
        self._bridged_gap = 0  # bridge calls since the last beat
        self._last_bridge_s = -math.inf
        # ``quiet_at``: the largest gap after which a round needs ``stream_round``
        self._quiet_gap_s = min(stall_s, bridge_after_s) if bridge_after_s > 0 else stall_s

    @property
    def armed(self) -> bool:
        return self._armed

    def check(self) -> bool:
        """True when tripped; trips now if armed and no beat came for ``stall_s``."""
        with self._lock:
            if self._armed and not self.tripped and self._now() - self._last_beat > self.stall_s:
                self._trip_locked(self._last_beat)
            tripped = self.tripped
        if not self.threaded:
            self._serve_pending()
        return tripped

    def beat(self) -> bool:
        """The setpoint loop's tick: False when tripped (now, after a gap, or before)."""
        with self._lock:
            now = self._now()
            if self._armed and not self.tripped and now - self._last_beat > self.stall_s:
                self._trip_locked(self._last_beat)
            if self._bridged_gap:
                log.info("event loop late by %.2f s: %d fresh setpoint rounds went out "
                         "meanwhile (%s)", now - self._last_beat, self._bridged_gap,
                         "the dead-man's bridge" if self.bridge is not None
                         else "the setpoint thread")
                self._bridged_gap = 0
            self._last_beat = now
            ok = not self.tripped
        if not self.threaded:
            self._serve_pending()
        return ok

    def arm(self) -> None:
        """Start watching (the vehicles are flying on setpoints)."""
        with self._lock:
            self._last_beat = self._now()
            self._armed = True

    def disarm(self) -> None:
        self._armed = False

    def reset(self) -> None:
        with self._lock:
            self._set_tripped(False)
            self.trip_stall_start_s = self.trip_commanded_s = None
            self._last_beat = self._now()

    def start(self) -> None:
        if self._thread is None and self.threaded:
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

    def _set_tripped(self, tripped: bool) -> None:
        """``tripped`` changed (call with the lock held), under the gate's lock and bumped."""
        gate = self.gate
        if gate is None:
            self.tripped = tripped
            return
        with gate.lock:
            self.tripped = tripped
            gate.bump()

    def quiet_at(self, now_s: float) -> bool:
        """Whether a round at ``now_s`` may skip ``stream_round``'s lock: not armed, or the
        loop's last beat within ``stall_s`` (and ``bridge_after_s`` when bridging), so that
        round would neither trip nor count as bridged. A lock-free read: ``tripped`` itself is
        the gate's to exclude (module docstring)."""
        return not self._armed or now_s - self._last_beat <= self._quiet_gap_s

    def _trip_locked(self, last_beat_s: float) -> None:
        self._set_tripped(True)
        self._holds_pending = True
        self.trip_stall_start_s = last_beat_s
        log.warning("event loop stalled for %.2f s: commanding Hold on every vehicle",
                    self._now() - last_beat_s)
        self._wake.set()

    def bridge_if_late(self) -> bool:
        """Send a round of fresh setpoints through ``bridge`` when armed, not tripped and the
        loop is more than ``bridge_after_s`` late (at most one round per ``bridge_period_s``).
        True when a round was sent."""
        with self._lock:
            now = self._now()
            if (self.bridge is None or not self._armed or self.tripped
                    or now - self._last_beat <= self.bridge_after_s
                    or now - self._last_bridge_s < 0.5 * self.bridge_period_s):
                return False
            if now - self._last_beat > self.stall_s:
                return False  # a stall: check() trips, the Hold follows
            self._last_bridge_s = now
            try:
                self.bridge()
            except Exception:  # the thread must survive anything
                log.exception("dead-man setpoint bridge failed")
                return False
            self.bridged += 1
            self._bridged_gap += 1
            return True

    def stream_round(self, send: Callable[[], None]) -> bool:
        """The setpoint thread's round (fleet.stream.ticker): trip if armed and the event loop
        has not beaten for ``stall_s``; then, unless tripped, ``send()`` under the lock (so no
        round runs after a trip, before the Hold). A round while the loop is more than
        ``bridge_after_s`` late counts as bridged. True when sent."""
        with self._lock:
            now = self._now()
            gap = now - self._last_beat
            if self._armed and not self.tripped and gap > self.stall_s:
                self._trip_locked(self._last_beat)
            if self.tripped:
                return False
            send()
            if self._armed and self.bridge_after_s > 0 and gap > self.bridge_after_s:
                self.bridged += 1
                self._bridged_gap += 1
            return True

    def _wait_s(self) -> float:
        """Until the next bridge round could be due (or ``poll_s``)."""
        with self._lock:
            if self.bridge is None or not self._armed or self.tripped:
                return self.poll_s
            due = max(self._last_beat + self.bridge_after_s,
                      self._last_bridge_s + self.bridge_period_s)
            return min(self.poll_s, max(0.001, due - self._now() + 0.001))

    def _run(self) -> None:
        while not self._stop.is_set():
            self._wake.wait(self._wait_s())
            self._wake.clear()
            if self._stop.is_set():
                return
            if not self.check():
                self.bridge_if_late()
            self._serve_pending()

    def _serve_pending(self) -> None:
        """The Hold commands of a trip not yet served (the thread's round, or in line)."""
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

        self.trip_commanded_s = self._now()
        if self.threaded:
            threads = [threading.Thread(target=hold, args=(v,), name=f"deadman-{v.id}",
                                        daemon=True) for v in self.vehicles]
            for t in threads:
                t.start()
            for t in threads:
                t.join(timeout=HOLD_JOIN_S)
        else:
            for v in self.vehicles:
                hold(v)
        self.results = results
        log.warning("dead-man hold results: %s", results)
        if self.on_trip is not None:
            try:
                self.on_trip(last_beat_s, results)
            except Exception:
                log.exception("dead-man on_trip callback failed")
