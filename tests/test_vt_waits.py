"""Waits are events, not polling (fleet.stream.waits, fleet.link.telemetry's wakers): in virtual
time a polling wait would show in how often its condition is read and in when it returns."""

from __future__ import annotations

import asyncio
import threading

from fleet.link import VehicleTelemetry
from fleet.params import FlightTolerances
from fleet.stream import VirtualTime, run_virtual, wait_for_condition


def test_a_wait_wakes_when_the_event_is_set_and_reads_its_condition_only_then() -> None:
    calls = [0]
    flag = [False]

    async def main() -> tuple[bool, float]:
        loop = asyncio.get_running_loop()
        ev = asyncio.Event()

        def make_true() -> None:
            flag[0] = True
            ev.set()
        loop.call_later(3.013, make_true)
        t0 = loop.time()

        def cond() -> bool:
            calls[0] += 1
            return flag[0]
        ok = await wait_for_condition(cond, ev, 10.0)
        return ok, loop.time() - t0

    ok, waited_s = run_virtual(main(), VirtualTime(50.0))
    assert ok and abs(waited_s - 3.013) < 1e-9  # at the set, not at a polling step after it
    assert calls[0] == 2  # once before waiting, once when woken


def test_a_wait_ends_false_at_its_deadline_and_rechecks_a_clock_condition() -> None:
    async def main() -> tuple[bool, float, bool, float, int]:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        never = await wait_for_condition(lambda: False, asyncio.Event(), 7.5)
        t1 = loop.time()
        calls = [0]

        def clock_driven() -> bool:
            calls[0] += 1
            return loop.time() >= t1 + 1.2
        ok = await wait_for_condition(clock_driven, asyncio.Event(), 10.0, recheck_s=0.5)
        return never, t1 - t0, ok, loop.time() - t1, calls[0]

    never, waited_s, ok, clock_s, calls = run_virtual(main(), VirtualTime(50.0))
    assert not never and abs(waited_s - 7.5) < 1e-9
    assert ok and abs(clock_s - 1.5) < 1e-9 and calls == 4  # 0, 0.5, 1.0, 1.5 s


def test_telemetry_from_another_thread_wakes_a_wait_only_for_the_streams_it_reads() -> None:
    tel = VehicleTelemetry("uav1", 1, FlightTolerances())
    reads = [0]

    def healthy() -> bool:
        reads[0] += 1
        return tel.latest("health") is not None

    async def main() -> tuple[bool, int]:
        task = asyncio.ensure_future(tel.wait_until(healthy, 60.0))
        await asyncio.sleep(0)  # the wait registered its waker and read once
        heading = tel.make_callback("heading")  # 50 Hz on PX4: not a wake stream
        t = threading.Thread(target=lambda: [heading(float(i), None) for i in range(200)])
        t.start()
        t.join()
        for _ in range(5):
            await asyncio.sleep(0)
        reads_before = reads[0]
        health = tel.make_callback("health")
        threading.Thread(target=lambda: health(object(), None)).start()
        return await task, reads_before

    ok, reads_before = asyncio.run(main())
    assert reads_before == 1  # 200 heading samples did not wake it
    assert ok and reads[0] == 2  # the health sample did, once
