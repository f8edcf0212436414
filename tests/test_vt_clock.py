"""The virtual-time event loop (fleet.stream.virtual_time) and the one-clock parts that run on
it: asyncio's own waits, the mission clock's ticks and the thread-less dead-man."""

from __future__ import annotations

import asyncio

import pytest

from fleet.safety import DeadMan
from fleet.stream import Clock, VirtualTime, run_virtual


def test_sleeps_and_timeouts_move_virtual_time_exactly_and_only_when_idle() -> None:
    vt = VirtualTime(100.0)

    async def main() -> list[float]:
        loop = asyncio.get_running_loop()
        seen = [loop.time()]
        await asyncio.sleep(250.0)
        seen.append(loop.time())
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(asyncio.Event().wait(), 5.0)
        seen.append(loop.time())
        for _ in range(1000):  # tiny waits end (no clock-resolution livelock)
            await asyncio.sleep(1e-15)
        sum(range(100_000))  # work: virtual time stands still
        seen.append(loop.time())
        vt.stall(2.0)  # an injected stall: time moves without a yield
        seen.append(loop.time())
        return seen

    seen = run_virtual(main(), vt)
    assert seen[0] == 100.0
    assert seen[1] == pytest.approx(350.0, abs=1e-9)
    assert seen[2] == pytest.approx(355.0, abs=1e-9)
    assert seen[3] == pytest.approx(355.0, abs=1e-9)
    assert seen[4] == pytest.approx(357.0, abs=1e-9) and vt.stalled_s == 2.0


def test_mission_clock_ticks_on_virtual_time_are_never_late() -> None:
    vt = VirtualTime()
    clock = Clock(vt, pause_decel_s=1.0, resume_accel_s=1.0)

    async def main() -> list[float]:
        clock.start()
        taus = []
        async for tick in clock.ticks(20.0):
            taus.append(tick.state.tau_s)
            if tick.index == 3:
                clock.pause()
            if tick.index == 100:
                return taus
        return taus

    taus = run_virtual(main(), vt)
    assert clock.stats.late == 0 and clock.stats.skipped == 0
    assert taus[:4] == pytest.approx([0.0, 0.05, 0.10, 0.15])
    assert taus[-1] == pytest.approx(0.15 + 0.5, abs=1e-9)  # a full 1 -> 0 ramp adds 0.5 s


class _Held:
    id = "uav1"

    def __init__(self) -> None:
        self.holds = 0

    def emergency_hold_blocking(self) -> str:
        self.holds += 1
        return "hold ok"


def test_threadless_deadman_trips_at_the_beat_after_an_injected_stall_and_holds() -> None:
    vt = VirtualTime()
    held = _Held()
    trips: list[float] = []
    dm = DeadMan([held], stall_s=0.5, time_fn=vt.now, thread=False,
                 on_trip=lambda start, _res: trips.append(start))
    dm.start()  # no thread
    dm.arm()
    vt.stall(0.4)
    assert dm.beat() and held.holds == 0  # under stall_s: nothing
    t_beat = vt.now()
    vt.stall(0.6)
    assert not dm.beat()  # the gap is seen before anything is sent
    assert dm.tripped and held.holds == 1 and trips == [t_beat]
    assert not dm.beat() and held.holds == 1  # one Hold round per trip
    dm.stop()
