"""The event loop's periodic tasks between the setpoint thread's deadlines (fleet.stream.off_beat)
and the tick deadlines recorded beside each lateness sample (what bench/bench_timer.py pairs)."""

from __future__ import annotations

import asyncio
import itertools
import threading

import pytest

from fleet.stream import Clock, FakeTime, OffBeat

T0_S, PERIOD_S = 1000.0, 0.05  # a 20 Hz setpoint grid


def test_next_after_is_the_mid_point_between_two_deadlines() -> None:
    ob = OffBeat(FakeTime(T0_S))
    assert ob.next_after(1234.5) == 1234.5  # no grid: unchanged
    ob.start(T0_S, PERIOD_S)
    assert ob.next_after(T0_S) == pytest.approx(T0_S + 0.025)
    assert ob.next_after(T0_S + 0.025) == pytest.approx(T0_S + 0.025)  # already on one
    assert ob.next_after(T0_S + 0.026) == pytest.approx(T0_S + 0.075)
    assert ob.next_after(T0_S - 0.03) == pytest.approx(T0_S - 0.025)
    with pytest.raises(ValueError, match="positive"):
        ob.start(T0_S, 0.0)
    ob.stop()
    assert ob.grid is None


def _wakes(ob: OffBeat, ft: FakeTime, period_s: float, n: int, work_s: float = 0.0,
           stall_at: int = -1, stall_s: float = 0.0) -> list[float]:
    async def main() -> list[float]:
        out: list[float] = []
        last_s: float | None = None
        for i in range(n):
            last_s = await ob.sleep(period_s, last_s)
            out.append(ft.now())
            ft.advance(work_s + (stall_s if i == stall_at else 0.0))
        return out
    return asyncio.run(main())


def test_a_task_at_the_stream_rate_wakes_mid_period_without_drift() -> None:
    ft = FakeTime(T0_S + 0.0031)  # the loop task starts a little after the stream
    ob = OffBeat(ft)
    ob.start(T0_S, PERIOD_S)
    wakes = _wakes(ob, ft, PERIOD_S, 400, work_s=0.004)  # work does not shift the next wake
    for k, t in enumerate(wakes):
        assert t == pytest.approx(T0_S + 0.025 + k * PERIOD_S, abs=1e-9)


def test_slower_task_lands_mid_period_and_a_stall_restarts_from_now() -> None:
    ft = FakeTime(T0_S)
    ob = OffBeat(ft)
    ob.start(T0_S, PERIOD_S)
    wakes = _wakes(ob, ft, 0.1, 30, stall_at=10, stall_s=0.53)  # 10 Hz, one 530 ms stall
    phase = [((t - T0_S) / PERIOD_S) % 1.0 for t in wakes]
    assert all(p == pytest.approx(0.5, abs=1e-6) for p in phase)
    gaps = [b - a for a, b in itertools.pairwise(wakes)]
    assert all(g == pytest.approx(0.1, abs=1e-6) for i, g in enumerate(gaps) if i != 10)
    assert gaps[10] == pytest.approx(0.55, abs=1e-6)  # no burst of missed wakes after it


def test_without_a_grid_it_sleeps_the_period() -> None:
    ft = FakeTime(T0_S)
    ob = OffBeat(ft)

    async def main() -> float:
        loop = asyncio.get_running_loop()
        t = loop.time()
        await ob.sleep(0.02, None)
        return loop.time() - t
    assert asyncio.run(main()) >= 0.02


def test_thread_ticks_record_the_deadline_of_each_sample() -> None:
    ft = FakeTime(T0_S)
    c = Clock(ft)
    stop = threading.Event()

    def on_tick(tick):  # late on every 7th tick, a send time on every other one
        if tick.index % 7 == 3:
            ft.extra_delay_s = 0.012
        if tick.index >= 100:
            stop.set()
        return tick.now_s + 0.001 if tick.index % 2 else None
    c.run_ticks(20.0, on_tick, stop, t0_s=T0_S)
    s = c.stats
    assert len(s.deadline_samples_s) == len(s.samples_s) == s.ticks
    for d, late in zip(s.deadline_samples_s, s.samples_s, strict=True):
        k = round((d - T0_S) / PERIOD_S)
        assert d == pytest.approx(T0_S + k * PERIOD_S)
        assert late == pytest.approx(0.012 if k % 7 == 4 else 0.0, abs=1e-9)
    assert len(s.sent_deadline_samples_s) == len(s.sent_samples_s) > 0
    for d, late in zip(s.sent_deadline_samples_s, s.sent_samples_s, strict=True):
        assert round((d - T0_S) / PERIOD_S) % 2 == 1
        assert late >= 0.001 - 1e-9

