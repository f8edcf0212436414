"""Mission clock: absolute deadlines, late ticks, pause/resume ramps with exact derivatives."""

from __future__ import annotations

import asyncio

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from fleet.stream import Clock, FakeTime, MonotonicTime


def _run(coro):
    return asyncio.run(coro)


def test_unstarted_clock_is_at_zero() -> None:
    c = Clock(FakeTime())
    s = c.state()
    assert (s.tau_s, s.rate, s.rate_dot) == (0.0, 0.0, 0.0)
    c.pause()  # pausing a clock that never ran is a no-op
    assert c.state().tau_s == 0.0
    with pytest.raises(RuntimeError):
        c.resume()


def test_ticks_have_absolute_deadlines_and_no_drift() -> None:
    ft = FakeTime(100.0)
    c = Clock(ft)
    c.start()

    async def main() -> list[float]:
        out = []
        async for tick in c.ticks(20.0):
            out.append(tick.deadline_s)
            ft.advance(0.013)  # work inside the tick does not shift later deadlines
            if tick.index == 2000:
                break
        return out

    deadlines = _run(main())
    assert deadlines[-1] == pytest.approx(100.0 + 2000 / 20.0, abs=1e-9)
    assert np.allclose(np.diff(deadlines), 0.05)
    assert c.state().tau_s == pytest.approx(ft.now() - 100.0)
    assert c.stats.late == 0


def test_late_ticks_are_counted_and_missed_ones_skipped() -> None:
    ft = FakeTime(0.0)
    c = Clock(ft)
    c.start()

    async def main() -> None:
        async for tick in c.ticks(10.0, late_tick_s=0.005):
            if tick.index == 5:
                ft.extra_delay_s = 0.02  # next wake-up 20 ms late
            if tick.index == 10:
                ft.advance(0.35)  # a long stall: deadlines 1.1 and 1.2 are past, 1.3 is late
            if tick.index >= 20:
                break

    _run(main())
    assert c.stats.late == 2
    assert c.stats.skipped == 2
    assert c.stats.max_lateness_s == pytest.approx(0.05)
    assert sorted(c.stats.samples_s)[-2] == pytest.approx(0.02)


def _numeric_check(c: Clock, t0: float, t1: float) -> None:
    ts = np.linspace(t0, t1, 4001)
    tau = np.array([c.state_at(t).tau_s for t in ts])
    rate = np.array([c.state_at(t).rate for t in ts])
    rdot = np.array([c.state_at(t).rate_dot for t in ts])
    dt = ts[1] - ts[0]
    assert np.allclose(np.gradient(tau, dt)[2:-2], rate[2:-2], atol=1e-4)
    assert np.allclose(np.gradient(rate, dt)[2:-2], rdot[2:-2], atol=2e-3)


def test_pause_ramp_is_smooth_with_exact_derivatives() -> None:
    ft = FakeTime(0.0)
    c = Clock(ft, pause_decel_s=2.0, resume_accel_s=1.0)
    c.start()
    ft.advance(5.0)
    c.pause()
    s = c.state()
    assert s.rate == 1.0 and s.rate_dot == 0.0  # C1 at the ramp start
    end = c.state_at(7.0)
    assert end.rate == 0.0 and end.rate_dot == 0.0
    assert end.tau_s == pytest.approx(5.0 + 1.0)  # integral of the ramp = T / 2
    peak = max(abs(c.state_at(5.0 + 2.0 * u).rate_dot) for u in np.linspace(0, 1, 101))
    assert peak == pytest.approx(1.5 / 2.0, rel=1e-3)  # bounded deceleration
    _numeric_check(c, 4.0, 8.0)
    assert c.paused and c.stopped is False  # still ramping at t = 5
    ft.advance(3.0)
    assert c.stopped
    frozen = c.mission_time_s
    ft.advance(10.0)
    assert c.mission_time_s == frozen
    c.resume()
    _numeric_check(c, ft.now() - 0.5, ft.now() + 2.0)
    ft.advance(1.0)
    assert c.rate == pytest.approx(1.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.booleans(), st.floats(0.05, 3.0)), min_size=1, max_size=6))
def test_random_pause_resume_sequences_stay_c1(ops: list[tuple[bool, float]]) -> None:
    """Any sequence of pause / resume keeps tau continuous, monotone and rate in [0, 1]."""
    ft = FakeTime(0.0)
    c = Clock(ft, pause_decel_s=1.0, resume_accel_s=1.5)
    c.start()
    for is_pause, wait in ops:
        (c.pause if is_pause else c.resume)()
        ft.advance(wait)
    ts = np.linspace(0.0, ft.now() + 1.0, 3000)
    states = [c.state_at(t) for t in ts]
    tau = np.array([s.tau_s for s in states])
    rate = np.array([s.rate for s in states])
    assert np.all(np.diff(tau) >= -1e-12)
    assert np.all((rate >= -1e-12) & (rate <= 1 + 1e-12))
    assert np.max(np.abs(np.diff(rate))) < 0.01  # no jumps in the rate


def test_real_time_ticks_are_roughly_on_time() -> None:
    c = Clock(MonotonicTime())
    c.start()

    async def main() -> int:
        async for tick in c.ticks(50.0):
            if tick.index >= 25:
                return tick.index
        return -1

    last = _run(main())
    assert c.stats.ticks + c.stats.skipped == last + 1  # every deadline yielded or skipped
    assert c.stats.max_lateness_s < 0.5  # generous: shared, loaded machine (targets: bench)


def test_thread_ticks_keep_the_same_deadlines_late_and_skip_rules() -> None:
    """``run_ticks`` (the setpoint thread's loop, fleet.stream.ticker) in virtual time: the
    deadlines, late counts and skips of the async ticks, and no tick once ``stop`` is set."""
    import threading

    ft = FakeTime(0.0)
    c = Clock(ft)
    c.start()
    stop = threading.Event()
    got: list[float] = []

    def on_tick(tick) -> None:  # type: ignore[no-untyped-def]
        got.append(tick.deadline_s)
        assert tick.state.tau_s == pytest.approx(tick.now_s)
        if tick.index == 5:
            ft.extra_delay_s = 0.02
        if tick.index == 10:
            ft.advance(0.35)
        if tick.index >= 20:
            stop.set()

    c.run_ticks(10.0, on_tick, stop, late_tick_s=0.005)
    assert got[-1] == pytest.approx(2.0) and len(got) == 19  # 0..20 with 11, 12 skipped
    assert (c.stats.late, c.stats.skipped) == (2, 2)
    assert c.stats.max_lateness_s == pytest.approx(0.05)


def test_thread_ticks_call_send_first_at_the_wake_up_before_the_tick() -> None:
    """``run_ticks``' ``send_first(deadline_s, woke_s)`` runs after each wake-up before the
    tick is built and ``on_tick`` runs; its time is the tick's send time when ``on_tick``
    sends nothing, ``on_tick``'s otherwise."""
    import threading

    ft = FakeTime(0.0)
    c = Clock(ft)
    c.start()
    stop = threading.Event()
    calls: list[tuple[str, float, float]] = []

    def send_first(deadline_s: float, woke_s: float) -> float | None:
        calls.append(("first", deadline_s, woke_s))
        ft.advance(0.001)  # its sends take 1 ms
        return ft.now()

    def on_tick(tick) -> float | None:  # type: ignore[no-untyped-def]
        calls.append(("tick", tick.deadline_s, tick.now_s))
        if tick.index == 2:
            ft.advance(0.002)
            return ft.now()  # it sent something too: its time counts
        if tick.index >= 3:
            stop.set()
        return None

    c.run_ticks(10.0, on_tick, stop, send_first=send_first)
    assert [k for k, _, _ in calls] == ["first", "tick"] * 4
    for (_, d1, w1), (_, d2, w2) in zip(calls[::2], calls[1::2], strict=True):
        assert d1 == d2 and w1 == w2 == pytest.approx(d1)  # the same wake-up, on time
    assert list(c.stats.sent_samples_s) == pytest.approx([0.001, 0.001, 0.003, 0.001])
    assert list(c.stats.samples_s) == pytest.approx([0.0] * 4)  # the wake-up, not the send


def test_tick_thread_sets_and_restores_the_switch_interval_and_stops_clean() -> None:
    import sys
    import threading

    from fleet.stream import TickThread

    c = Clock(MonotonicTime())
    c.start()
    ticked = threading.Event()
    after_stop: list[int] = []
    stopped = threading.Event()

    def on_tick(tick) -> None:  # type: ignore[no-untyped-def]
        if stopped.is_set():
            after_stop.append(tick.index)
        if tick.index >= 3:
            ticked.set()

    before = sys.getswitchinterval()
    t = TickThread(c, 100.0, on_tick, switch_interval_s=0.0003)
    t.start()
    try:
        assert sys.getswitchinterval() == pytest.approx(0.0003)
        assert ticked.wait(30.0)
    finally:
        t.stop()
        stopped.set()
    assert sys.getswitchinterval() == pytest.approx(before) and not t.running
    assert not after_stop and t.failed is None
    boom = TickThread(c, 100.0, lambda tick: 1 / 0)
    boom.start()
    assert boom._thread is not None
    boom._thread.join(30.0)  # the first tick raises: the thread ends (a hang guard)
    assert not boom.running and isinstance(boom.failed, ZeroDivisionError)
    boom.stop()
