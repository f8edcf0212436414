"""The virtual-time event loop (fleet.stream.virtual_time) and the one-clock parts that run on
it: asyncio's own waits, the mission clock's ticks and the thread-less dead-man."""

from __future__ import annotations

import asyncio
import copy
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.safety import DeadMan
from fleet.stream import Clock, VirtualTime, run_virtual

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan
from vt_helpers import VtFlight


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


def test_prepared_round_sends_what_was_prepared_only_when_nothing_changed() -> None:
    """The setpoint thread's round prepared before its sleep (fleet.mission.setpoint_round):
    on time and unchanged, the setpoint computed for the deadline goes out; after a clock
    change (pause), on a late tick, or with the stream stopped, what the live round sends."""
    from fleet.mission import PreparedRound, StreamMode
    from fleet.stream import Tick

    flight = VtFlight(synthetic_plan(2, n_captures=1))
    sent: list[tuple[str, Any]] = []
    checked: list[str] = []

    async def scenario(f: VtFlight, task: Any) -> None:
        m = f.m
        await f.executing(1.0)
        for vid, v in m.vehicles.items():  # a spy around the real links' send
            real = v.send_setpoint
            v.send_setpoint = (lambda sp, vid=vid, real=real:  # type: ignore[method-assign]
                               (sent.append((vid, sp)), real(sp))[1])
        pr = PreparedRound(m, max_late_s=0.005)

        def tick(deadline_s: float, late_s: float = 0.0) -> Tick:
            now = deadline_s + late_s
            return Tick(0, deadline_s, now, late_s, m.clock.state_at(now))

        def live(vid: str, t_s: float) -> Any:
            return m.runs[vid].gen.at(m.clock.state_at(t_s))

        d = m.clock.now_s() + 0.05
        pr.prepare(d)
        sent.clear()
        pr.send(tick(d))  # on time, nothing changed: the prepared ones
        assert pr.sent_prepared == 2 and pr.sent_live == 0
        for vid, sp in sent:
            assert np.allclose(sp.pos_ned, live(vid, d).pos_ned)
        d2 = d + 0.05
        pr.prepare(d2)
        before = {vid: live(vid, d2 + 0.004) for vid in m.ids}
        m.clock.pause()  # a new rate schedule: what was prepared is not sent
        sent.clear()
        pr.send(tick(d2, 0.004))
        assert pr.sent_prepared == 2 and pr.sent_live == 2
        for vid, sp in sent:
            assert np.allclose(sp.pos_ned, live(vid, d2 + 0.004).pos_ned)
            assert not np.allclose(sp.vel_ned, before[vid].vel_ned)  # the pause ramp shows
        m.clock.resume()
        d3 = d2 + 0.05
        pr.prepare(d3)
        sent.clear()
        pr.send(tick(d3, 0.2))  # late (a stall): computed for the time it runs
        assert pr.sent_live == 4
        for vid, sp in sent:
            assert np.allclose(sp.pos_ned, live(vid, d3 + 0.2).pos_ned)
        d4 = d3 + 0.05
        pr.prepare(d4)
        r = m.runs["uav1"]
        r.stop_stream()
        sent.clear()
        pr.send(tick(d4))
        r.stream, r.offboard_ok = StreamMode.PLAN, True  # (no time passed: the flight goes on)
        assert [vid for vid, _ in sent] == ["uav2"]  # nothing to a stopped stream
        d5 = d4 + 0.05
        pr.prepare(d5)
        m.generators["uav1"] = copy.copy(m.runs["uav1"].gen)  # replaced (the bench's drift)
        sent.clear()
        n_live = pr.sent_live
        pr.send(tick(d5))
        # the prepared one first, the replaced generator's computed after it
        assert [vid for vid, _ in sent] == ["uav2", "uav1"] and pr.sent_live == n_live + 1
        assert np.allclose(sent[1][1].pos_ned, live("uav1", d5).pos_ned)
        checked.append("ok")
        await m.land()  # the rest of the plan is not this test's subject

    res = flight.fly(scenario)
    assert checked == ["ok"] and all(res.landed.values())


def test_prepared_round_packed_hands_the_packed_setpoint_to_send_packed() -> None:
    """With ``packed`` (FlightTolerances.setpoint_send_gil_held) the round packs each prepared
    setpoint before the sleep and sends that with ``send_packed``; a live one (a late tick)
    still goes through ``send_setpoint``."""
    from fleet.mission import PreparedRound
    from fleet.stream import Tick

    flight = VtFlight(synthetic_plan(1, n_captures=1))
    calls: list[tuple[str, Any]] = []
    checked: list[str] = []

    async def scenario(f: VtFlight, task: Any) -> None:
        m = f.m
        await f.executing(1.0)
        v = m.vehicles["uav1"]
        real_packed, real_sp = v.send_packed, v.send_setpoint
        inside: list[bool] = []  # the in-process send_packed sends through send_setpoint

        def spy_packed(p: Any) -> None:
            calls.append(("packed", p))
            inside.append(True)
            try:
                real_packed(p)
            finally:
                inside.pop()

        def spy_live(sp: Any) -> None:
            if not inside:
                calls.append(("live", sp))
            real_sp(sp)

        v.send_packed = spy_packed  # type: ignore[method-assign]
        v.send_setpoint = spy_live  # type: ignore[method-assign]
        pr = PreparedRound(m, max_late_s=0.005, packed=True)
        d = m.clock.now_s() + 0.05
        pr.prepare(d)
        pr.send(Tick(0, d, d, 0.0, m.clock.state_at(d)))
        want = m.runs["uav1"].gen.at(m.clock.state_at(d))
        assert [k for k, _ in calls] == ["packed"]
        assert np.allclose(calls[0][1].pos_ned, want.pos_ned)  # in-process: packed = setpoint
        calls.clear()
        d2 = d + 0.05
        pr.prepare(d2)
        pr.send(Tick(1, d2, d2 + 0.2, 0.2, m.clock.state_at(d2 + 0.2)))  # late: live
        assert [k for k, _ in calls] == ["live"] and pr.sent_live == 1
        checked.append("ok")
        await m.land()

    res = flight.fly(scenario)
    assert checked == ["ok"] and all(res.landed.values())


def test_prepared_round_send_first_sends_the_prepared_ones_and_send_only_the_rest() -> None:
    """The setpoint thread's first act after a wake-up (``send_first`` after ``arm``): the
    setpoints prepared for that deadline that are still valid and nothing else; ``send`` of the
    same tick then sends only what it left (here: nothing, or a stopped stream restarted in
    another mode); a wake-up later than ``max_late_s`` sends none first, all of them live."""
    from fleet.mission import PreparedRound, StreamMode
    from fleet.stream import Tick

    flight = VtFlight(synthetic_plan(2, n_captures=1))
    sent: list[str] = []
    checked: list[str] = []

    async def scenario(f: VtFlight, task: Any) -> None:
        m = f.m
        await f.executing(1.0)
        for vid, v in m.vehicles.items():
            real = v.send_setpoint
            v.send_setpoint = (lambda sp, vid=vid, real=real:  # type: ignore[method-assign]
                               (sent.append(vid), real(sp))[1])
        pr = PreparedRound(m, max_late_s=0.005)

        def tick(deadline_s: float, late_s: float = 0.0) -> Tick:
            now = deadline_s + late_s
            return Tick(0, deadline_s, now, late_s, m.clock.state_at(now))

        d = m.clock.now_s() + 0.05
        pr.prepare(d)
        sent.clear()
        pr.arm(d, d + 0.001)
        pr.send_first()
        assert sorted(sent) == ["uav1", "uav2"] and pr.first_sent == 2
        assert not pr.rest(tick(d, 0.001))
        pr.send(tick(d, 0.001))
        assert len(sent) == 2 and pr.last_sent == 0 and pr.sent_live == 0
        d2 = d + 0.05
        pr.prepare(d2)
        m.runs["uav2"].stream = StreamMode.HOVER  # another mode: not the prepared plan
        m.runs["uav2"].hover_enu = m.samples()["uav2"].pos_enu
        sent.clear()
        pr.arm(d2, d2)
        pr.send_first()
        assert sent == ["uav1"] and pr.rest(tick(d2))
        pr.send(tick(d2))
        assert sent == ["uav1", "uav2"] and pr.last_sent == 1 and pr.sent_live == 1
        m.runs["uav2"].stream = StreamMode.PLAN
        d3 = d2 + 0.05
        pr.prepare(d3)
        sent.clear()
        pr.arm(d3, d3 + 0.2)  # late (a stall): nothing prepared goes out
        pr.send_first()
        assert sent == [] and pr.first_sent == 0 and pr.rest(tick(d3, 0.2))
        pr.send(tick(d3, 0.2))
        assert sorted(sent) == ["uav1", "uav2"] and pr.sent_live == 3
        checked.append("ok")
        await m.land()

    res = flight.fly(scenario)
    assert checked == ["ok"] and all(res.landed.values())
