"""The mission clock: one mission time for every vehicle, with a smoothly variable rate.

Mission time ``tau`` (seconds along the plan) advances at ``rate`` times wall time. Pausing ramps
the rate from its current value to 0, resuming ramps it back to 1; each ramp uses the smoothstep
``s(u) = 3u^2 - 2u^3`` over a duration proportional to the rate change (``pause_decel_s`` for a
full 1 -> 0 ramp), so rate and its derivative are continuous at both ends of a ramp that starts
from a constant rate and ``tau`` is C2 there (C1 always). The setpoint layer uses the chain rule:

    velocity     = traj'(tau) * rate
    acceleration = traj''(tau) * rate^2 + traj'(tau) * rate_dot

and ``state_at(t)`` returns ``tau``, ``rate`` and ``rate_dot`` in closed form (the integral of the
smoothstep is ``u^3 - u^4 / 2``), so nothing is integrated numerically and nothing drifts. Every
vehicle decelerates along its own planned path with the same time scaling, so the relative timing
of the plan (and with it the planned separation) is kept during a pause.

Ticks: ``ticks(rate_hz)`` (async, on the event loop) and ``run_ticks(rate_hz, on_tick, stop)``
(blocking, in a thread of its own) tick at absolute deadlines ``t0 + k / rate_hz`` (no
accumulating drift); a tick more than ``late_tick_s`` after its deadline is counted late;
deadlines already a whole period in the past are skipped (counted) rather than bursted. Both
keep the same ``TickStats``.

Why the flight setpoints tick in a thread of their own (fleet.stream.ticker, used by
fleet.mission.fleet_mission) and not on the event loop: an event-loop tick waits for whatever
callback runs on the loop when its deadline passes (the safety monitor, the telemetry recorder,
capture tasks, every other loop task). Measured on PX4 SIH (bench/bench_fleet.py --px4, both
kinds of ticks in the same flight, docs/benchmarks.md): event-loop ticks p99 3.5-8.2x the
bare-timer floor measured at the same time, the setpoint thread's 1.6-2.2x (load 18-25 on 2
cores); the setpoints on the loop gave 10.1x both idle and at load 21. A thread sleeping in
``time.sleep`` (the bare timer's own call) only waits, once woken, for the GIL: at most
``sys.getswitchinterval()`` while the holder runs (CPython then makes it drop the GIL; the
mission lowers the interval while it flies, ``FlightTolerances.gil_switch_interval_s``), but as
long as the OS keeps a preempted holder off the CPU, which on a loaded machine is what is left
of the difference to the floor. The per-tick work is kept small for the same reason (the GIL is
held through it): ~0.04 ms per vehicle (fleet.stream.fast_eval, planner.frames' affine map). A
late tick still computes the setpoint for the time it actually runs, so lateness delays a
setpoint, never distorts it. The thread reads the clock without a lock: a ramp is one immutable
object replaced by one reference assignment, and ``state_at`` reads it once.

The time source is injectable (``TimeSource``, fleet.stream.time_source): ``MonotonicTime`` for
flight, ``FakeTime`` or ``VirtualTime`` (fleet.stream.virtual_time) for tests. The tick lateness
and work figures: ``TickStats`` (fleet.stream.tick_stats).
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import AsyncIterator, Callable
from dataclasses import dataclass

from fleet.stream.send_gate import SendGate
from fleet.stream.tick_stats import TickStats
from fleet.stream.time_source import MonotonicTime, TimeSource

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class ClockState:
    """Mission time ``tau_s``, its rate d tau / dt and the rate's derivative (1/s)."""

    t_s: float
    tau_s: float
    rate: float
    rate_dot: float


@dataclass(frozen=True)
class Tick:
    index: int
    deadline_s: float
    now_s: float
    lateness_s: float
    state: ClockState


def _smoothstep(u: float) -> float:
    return u * u * (3.0 - 2.0 * u)


def _smoothstep_integral(u: float) -> float:
    """Integral of the smoothstep from 0 to u."""
    return u ** 3 - 0.5 * u ** 4


@dataclass(frozen=True)
class _Ramp:
    t0_s: float
    dur_s: float
    tau0_s: float
    r0: float
    r1: float

    def state(self, t_s: float) -> ClockState:
        dt = t_s - self.t0_s
        if dt <= 0.0:
            return ClockState(t_s, self.tau0_s + self.r0 * dt, self.r0, 0.0)
        if dt >= self.dur_s:
            tau_end = self.tau0_s + self.dur_s * (self.r0 + 0.5 * (self.r1 - self.r0))
            return ClockState(t_s, tau_end + self.r1 * (dt - self.dur_s), self.r1, 0.0)
        u = dt / self.dur_s
        dr = self.r1 - self.r0
        tau = self.tau0_s + self.dur_s * (self.r0 * u + dr * _smoothstep_integral(u))
        rate = self.r0 + dr * _smoothstep(u)
        rate_dot = dr * 6.0 * u * (1.0 - u) / self.dur_s
        return ClockState(t_s, tau, rate, rate_dot)


class Clock:
    """The mission clock. Not started: tau = 0, rate 0. ``start()`` makes tau = 0 at rate 1.

    ``pause_decel_s``: duration of a full 1 -> 0 ramp (peak |rate_dot| = 1.5 / pause_decel_s);
    ``resume_accel_s``: of a full 0 -> 1 ramp. Partial ramps are proportionally shorter.
    """

    def __init__(self, time_source: TimeSource | None = None, pause_decel_s: float = 3.0,
                 resume_accel_s: float = 3.0) -> None:
        if pause_decel_s <= 0 or resume_accel_s <= 0:
            raise ValueError("ramp durations must be positive")
        self.time_source: TimeSource = time_source or MonotonicTime()
        self.pause_decel_s = pause_decel_s
        self.resume_accel_s = resume_accel_s
        self._ramp: _Ramp | None = None
        self.start_s: float | None = None
        self.target_rate = 0.0
        self.stats = TickStats()
        # bumped after every change of the rate schedule (fleet.stream.send_gate); None: none
        self.gate: SendGate | None = None

    def _set_ramp(self, ramp: _Ramp | None) -> None:
        """The new rate schedule (one reference assignment), then the gate's bump."""
        self._ramp = ramp
        if self.gate is not None:
            self.gate.bump()

    # --- state ---------------------------------------------------------------------------
    @property
    def started(self) -> bool:
        return self._ramp is not None

    def now_s(self) -> float:
        return self.time_source.now()

    def state_at(self, t_s: float) -> ClockState:
        ramp = self._ramp  # one read: a thread (fleet.stream.ticker) may call this
        if ramp is None:
            return ClockState(t_s, 0.0, 0.0, 0.0)
        return ramp.state(t_s)

    def state(self) -> ClockState:
        return self.state_at(self.time_source.now())

    @property
    def schedule(self) -> object:
        """The rate schedule now (an immutable object replaced by every start, pause, resume,
        freeze and reset): ``state_at`` of the same schedule gives the same state."""
        return self._ramp

    @property
    def mission_time_s(self) -> float:
        return self.state().tau_s

    @property
    def rate(self) -> float:
        return self.state().rate

    @property
    def paused(self) -> bool:
        """True once a pause was asked for (also while still decelerating)."""
        return self.started and self.target_rate == 0.0

    @property
    def stopped(self) -> bool:
        """True when mission time no longer moves."""
        st = self.state()
        return self.started and st.rate == 0.0 and st.rate_dot == 0.0

    # --- control -------------------------------------------------------------------------
    def start(self, at_s: float | None = None, tau0_s: float = 0.0) -> None:
        t = self.time_source.now() if at_s is None else at_s
        self.start_s = t
        self._set_ramp(_Ramp(t, 0.0, tau0_s, 1.0, 1.0))
        self.target_rate = 1.0
        log.info("mission clock started at tau=%.3f s", tau0_s)

    def reset(self) -> None:
        """Not started again (a new sortie, fleet.mission.sorties): ``start()`` begins at tau0
        again."""
        self._set_ramp(None)
        self.start_s = None
        self.target_rate = 0.0

    def _ramp_to(self, r1: float, full_s: float) -> None:
        if self._ramp is None:
            raise RuntimeError("the mission clock has not been started")
        now = self.time_source.now()
        st = self._ramp.state(now)
        self.target_rate = r1
        dur = full_s * abs(r1 - st.rate)
        if dur <= 1e-9:
            self._set_ramp(_Ramp(now, 0.0, st.tau_s, r1, r1))
        else:
            self._set_ramp(_Ramp(now, dur, st.tau_s, st.rate, r1))

    def pause(self) -> None:
        """Ramp the rate to 0 over ``pause_decel_s`` (scaled by the current rate)."""
        if self.target_rate != 0.0:
            self._ramp_to(0.0, self.pause_decel_s)
            log.info("mission clock pausing at tau=%.2f s", self.mission_time_s)

    def resume(self) -> None:
        """Ramp the rate back to 1 over ``resume_accel_s``."""
        if self.target_rate != 1.0:
            self._ramp_to(1.0, self.resume_accel_s)
            log.info("mission clock resuming at tau=%.2f s", self.mission_time_s)

    def freeze(self, at_s: float | None = None) -> None:
        """Stop mission time at once (vehicles are being held by their autopilots); with
        ``at_s`` (monotonic, <= now) at the mission time it had then (a stall's start)."""
        if self._ramp is None:
            return
        now = self.time_source.now()
        st = self._ramp.state(now if at_s is None else min(at_s, now))
        self._set_ramp(_Ramp(now, 0.0, st.tau_s, 0.0, 0.0))
        self.target_rate = 0.0

    def ramp_end_s(self) -> float:
        """Monotonic time at which the current ramp ends."""
        if self._ramp is None:
            return self.time_source.now()
        return self._ramp.t0_s + self._ramp.dur_s

    # --- ticks ---------------------------------------------------------------------------
    def _record(self, k: int, deadline_s: float, late_tick_s: float,
                woke_s: float | None = None) -> Tick:
        """Count the tick woken at ``woke_s`` (default now) for ``deadline_s``; the tick to
        hand to the consumer."""
        now = self.time_source.now() if woke_s is None else woke_s
        lateness = max(0.0, now - deadline_s)
        s = self.stats
        s.ticks += 1
        s.samples_s.append(lateness)
        s.deadline_samples_s.append(deadline_s)
        s.max_lateness_s = max(s.max_lateness_s, lateness)
        if lateness > late_tick_s:
            s.late += 1
            log.debug("setpoint tick %d late by %.1f ms", k, lateness * 1e3)
        return Tick(k, deadline_s, now, lateness, self.state_at(now))

    def _next_index(self, k: int, t0_s: float, period_s: float) -> int:
        """The tick after ``k``: whole periods already past skipped."""
        k += 1
        return k + max(0, int((self.time_source.now() - (t0_s + k * period_s)) // period_s))

    def _account(self, k: int, k_next: int, work_s: float) -> None:
        """Tick ``k`` done (its consumer's CPU time ``work_s``), ``k_next`` the next one."""
        s = self.stats
        s.work_samples_s.append(work_s)
        s.max_work_s = max(s.max_work_s, work_s)
        s.skipped += max(0, k_next - k - 1)

    def _next(self, k: int, t0_s: float, period_s: float, work_s: float) -> int:
        """After tick ``k`` (its consumer's CPU time ``work_s``): the next tick's index, whole
        periods already past skipped (and counted)."""
        k_next = self._next_index(k, t0_s, period_s)
        self._account(k, k_next, work_s)
        return k_next

    @staticmethod
    def _period_s(rate_hz: float) -> float:
        if not 0 < rate_hz <= 1000:
            raise ValueError(f"tick rate must be in (0, 1000] Hz, got {rate_hz}")
        return 1.0 / rate_hz

    async def ticks(self, rate_hz: float, late_tick_s: float = 0.005,
                    t0_s: float | None = None) -> AsyncIterator[Tick]:
        """Yield forever at absolute deadlines ``t0 + k / rate_hz`` (on the event loop;
        ``t0_s``, default now)."""
        period = self._period_s(rate_hz)
        src = self.time_source
        # per-tick work (CPU) figures are for real time; in virtual time they cost a syscall
        # a tick for nothing (fleet.stream.virtual_time)
        cpu: Callable[[], float] = (
            (lambda: 0.0) if getattr(src, "virtual", False) else time.thread_time)
        t0 = src.now() if t0_s is None else t0_s
        k = 0
        while True:
            deadline = t0 + k * period
            await src.sleep_until(deadline)
            tick = self._record(k, deadline, late_tick_s)
            cpu0 = cpu()
            yield tick
            k = self._next(k, t0, period, cpu() - cpu0)

    def run_ticks(self, rate_hz: float, on_tick: Callable[[Tick], float | None],
                  stop: threading.Event, late_tick_s: float = 0.005,
                  prepare: Callable[[float], None] | None = None,
                  t0_s: float | None = None,
                  send_first: Callable[[float, float], float | None] | None = None) -> None:
        """Call ``on_tick`` at absolute deadlines ``t0 + k / rate_hz`` (``t0_s``, default now)
        until ``stop`` is set, blocking the calling thread (``TimeSource.sleep_until_blocking``);
        ``stop`` is looked at after every sleep, so no tick starts once it is set.

        ``on_tick`` returns the time (``TimeSource.now``) its setpoints left, or None (nothing
        sent): the send lateness (``TickStats.sent_samples_s``). ``prepare(deadline_s)``, when
        given, runs after each tick (and before the first sleep) with the next deadline, so the
        work that does not depend on the wake-up time is done before sleeping.
        ``send_first(deadline_s, woke_s)``, when given, runs right after the wake-up's clock
        read, before the tick is counted or built (what was prepared goes out with nothing in
        front of it: after the wake-up the thread can be preempted, and every line there is
        send lateness); it returns the time its sends left, or None, and is the tick's send
        time when ``on_tick`` then sends nothing. The CPU time of all of them counts in the
        tick's work."""
        period = self._period_s(rate_hz)
        src = self.time_source
        t0 = src.now() if t0_s is None else t0_s
        k = 0
        if prepare is not None:
            prepare(t0)
        while not stop.is_set():
            deadline = t0 + k * period
            cpu0 = time.thread_time()
            src.sleep_until_blocking(deadline)
            if stop.is_set():
                return
            woke = src.now()
            first_s = send_first(deadline, woke) if send_first is not None else None
            tick = self._record(k, deadline, late_tick_s, woke)
            sent_s = on_tick(tick)
            if sent_s is None:
                sent_s = first_s
            if sent_s is not None:
                late = max(0.0, sent_s - deadline)
                self.stats.sent_samples_s.append(late)
                self.stats.sent_deadline_samples_s.append(deadline)
                self.stats.max_sent_lateness_s = max(self.stats.max_sent_lateness_s, late)
            k_next = self._next_index(k, t0, period)
            if prepare is not None:
                prepare(t0 + k_next * period)
            self._account(k, k_next, time.thread_time() - cpu0)
            k = k_next
