"""The setpoint thread's one-check round (fleet.mission.setpoint_round.PreparedRound.send_whole,
fleet.stream.send_gate): every writer of what a prepared setpoint depends on bumps the gate's
epoch, and a prepared round never goes out after a pause, a Hold, an abort, a mode change, a
new generator or a dead-man trip; the writers that must exclude a round in flight
(``stop_stream``, the trip) bump under the lock the round holds while it sends."""

from __future__ import annotations

import copy
import sys
import threading
from pathlib import Path
from typing import Any

import numpy as np

from fleet.safety import DeadMan
from fleet.stream import FakeTime, SendGate

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan
from vt_helpers import VtFlight


class _Held:
    id = "uav1"

    def emergency_hold_blocking(self) -> str:
        return "hold ok"


def _other_thread_can_take(lock: Any) -> bool:
    """Whether another thread gets ``lock`` now (without waiting)."""
    got: list[bool] = []

    def take() -> None:
        ok = lock.acquire(blocking=False)
        got.append(ok)
        if ok:
            lock.release()

    t = threading.Thread(target=take)
    t.start()
    t.join()
    return got[0]


def test_every_writer_bumps_the_epoch_and_the_rest_does_not() -> None:
    """The clock's schedule, a run's stream mode and plan generator, the generator's inputs and
    the dead-man's trip and reset each change the epoch; the correction, a hover point, the
    offboard flag do not (a prepared plan setpoint does not depend on them)."""
    flight = VtFlight(synthetic_plan(2, n_captures=1))
    checked: list[str] = []

    async def scenario(f: VtFlight, task: Any) -> None:
        m = f.m
        await f.executing(1.0)
        gate, r, gen = m.gate, m.runs["uav1"], m.runs["uav1"].gen
        assert gen.gate is gate  # the run's plan generator got the mission's gate
        seen = {gate.epoch}

        def bumped(what: str) -> None:
            assert gate.epoch not in seen, f"{what} did not bump the epoch"
            seen.add(gate.epoch)

        def unchanged(what: str) -> None:
            assert gate.epoch in seen and gate.epoch == max(seen), f"{what} bumped the epoch"

        m.clock.pause()
        bumped("pause")
        m.clock.resume()
        bumped("resume")
        r.stream = r.stream
        bumped("stream mode (even the same)")
        gen.lead_s = gen.lead_s + 0.0
        bumped("lead")
        gen.acc_xy_gain = gen.acc_xy_gain
        bumped("acceleration gain")
        gen.drag_per_s = gen.drag_per_s
        bumped("drag")
        gen.frame = gen.frame
        bumped("frame")
        gen.trajectory = gen.trajectory
        bumped("trajectory")
        new = copy.copy(gen)
        new.gate = None
        m.generators["uav1"] = new  # through the view: the run's field
        bumped("new generator")
        assert new.gate is gate
        new.lead_s = new.lead_s
        bumped("the new generator's lead")
        gen.lead_s = 0.3  # the replaced one no longer streams... it still has the gate: a bump
        bumped("the old generator's lead (harmless: one more fallback)")
        r.hover_enu = np.zeros(3)
        r.offboard_ok = r.offboard_ok
        new.correction = None
        unchanged("hover point, offboard flag, correction")
        m.deadman._trip_locked(m.clock.now_s())  # the trip as check/beat/stream_round do it
        bumped("dead-man trip")
        m.deadman.reset()
        bumped("dead-man reset")
        checked.append("ok")
        await m.land()

    res = flight.fly(scenario)
    assert checked == ["ok"] and all(res.landed.values())


def test_send_whole_sends_the_prepared_round_only_when_nothing_changed() -> None:
    """On time and unchanged, every prepared setpoint goes out (the plan at the deadline) with
    the gate's lock held; after a pause, a mode change, a new generator, a stopped stream, a
    dead-man trip, on a late wake-up or when the loop has not beaten for the dead-man's gap,
    nothing goes out (the caller then falls back to the per-vehicle checks); after an abort's
    Hold, nothing is sent even by the fallback."""
    from fleet.mission import PreparedRound, StreamMode
    from fleet.stream import Tick

    flight = VtFlight(synthetic_plan(2, n_captures=1))
    sent: list[tuple[str, Any]] = []
    locked: list[bool] = []
    checked: list[str] = []

    async def scenario(f: VtFlight, task: Any) -> None:
        m = f.m
        await f.executing(1.0)
        for vid, v in m.vehicles.items():  # a spy around the real links' send
            real = v.send_setpoint

            def spy(sp: Any, vid: str = vid, real: Any = real) -> None:
                sent.append((vid, sp))
                locked.append(not _other_thread_can_take(m.gate.lock))
                real(sp)

            v.send_setpoint = spy  # type: ignore[method-assign]
        pr = PreparedRound(m, max_late_s=0.005)
        # deadlines just after the loop's last beat (virtual time stands still meanwhile), each
        # one new: within the dead-man's quiet gap (1.5 ticks), as the off-beat loop keeps it
        step_s = 0.001
        d = m.clock.now_s() + 0.02

        def round_at(deadline_s: float, late_s: float = 0.0) -> bool:
            pr.prepare(deadline_s) if deadline_s != pr._deadline_s else None
            sent.clear()
            locked.clear()
            return pr.send_whole(deadline_s, deadline_s + late_s)

        assert round_at(d) and sorted(v for v, _ in sent) == ["uav1", "uav2"]
        assert all(locked) and pr.first_sent == 2  # under the gate's lock: no writer between
        for vid, sp in sent:
            want = m.runs[vid].gen.at(m.clock.state_at(d))
            assert np.allclose(sp.pos_ned, want.pos_ned)
        tick = Tick(0, d, d, 0.0, m.clock.state_at(d))
        assert not pr.rest(tick)  # send() has nothing left for that tick

        d += step_s
        pr.prepare(d)
        m.clock.pause()
        assert not round_at(d) and sent == []
        m.clock.resume()

        d += step_s
        pr.prepare(d)
        m.runs["uav2"].hover_enu = m.samples()["uav2"].pos_enu
        m.runs["uav2"].stream = StreamMode.HOVER
        assert not round_at(d) and sent == []
        m.runs["uav2"].stream = StreamMode.PLAN

        d += step_s
        pr.prepare(d)
        m.generators["uav1"] = copy.copy(m.runs["uav1"].gen)
        assert not round_at(d) and sent == []

        d += step_s
        pr.prepare(d)
        m.runs["uav1"].stop_stream()
        assert not round_at(d) and sent == []
        m.runs["uav1"].stream, m.runs["uav1"].offboard_ok = StreamMode.PLAN, True

        d += step_s
        assert not round_at(d, 0.2) and sent == []  # late: computed for when it runs instead

        d += step_s
        quiet_s = m.deadman._quiet_gap_s
        late_beat = m.deadman._last_beat + quiet_s + 0.001  # the loop late by more: not quiet
        pr.prepare(late_beat)
        assert not round_at(late_beat) and sent == []

        d += step_s
        pr.prepare(d)
        m.deadman._trip_locked(m.clock.now_s())
        assert not round_at(d) and sent == []
        assert not m.deadman.stream_round(pr.send_first) and sent == []  # the fallback neither
        m.deadman.reset()

        d += step_s
        assert round_at(d) and len(sent) == 2  # back to normal
        d += step_s
        pr.prepare(d)
        checked.append("ok")
        await m.abort()  # Hold now, then the planned return legs
        assert not round_at(d) and sent == []
        assert not m.deadman.stream_round(pr.send_first) or pr.first_sent == 0

    res = flight.fly(scenario)
    assert checked == ["ok"] and all(res.landed.values())


def test_stop_stream_and_a_trip_bump_under_the_lock_the_round_holds() -> None:
    """The writers that must exclude a round in flight bump with the gate's lock held (so they
    wait for a round holding it, and a round after them sees the new epoch); a dead-man
    ``quiet_at`` is true only when ``stream_round`` would neither trip nor count a bridged
    round."""
    from fleet.mission.vehicle_run import _VehicleRun  # the run alone, with its gate

    under_lock: list[bool] = []

    class SpyGate(SendGate):
        def bump(self) -> None:
            under_lock.append(not _other_thread_can_take(self.lock))
            super().bump()

    gate = SpyGate()
    r = _VehicleRun("uav1", gate)
    assert r.send_lock is gate.lock
    under_lock.clear()  # (its own fields' first values)
    r.stop_stream()
    assert under_lock == [True]

    ft = FakeTime(10.0)
    dm = DeadMan([_Held()], stall_s=0.5, time_fn=ft.now, thread=False, gate=gate,
                 bridge_after_s=0.1)
    assert dm.quiet_at(ft.now() + 100.0)  # not armed: nothing to trip
    dm.arm()
    assert dm.quiet_at(ft.now() + 0.1) and not dm.quiet_at(ft.now() + 0.11)  # bridging gap
    under_lock.clear()
    ft.advance(0.6)
    assert not dm.check() or dm.tripped
    assert dm.tripped and under_lock == [True]
    dm.reset()
    assert not dm.tripped and under_lock == [True, True]
    dm2 = DeadMan([_Held()], stall_s=0.5, time_fn=ft.now, thread=False)
    dm2.arm()
    assert dm2.quiet_at(ft.now() + 0.5) and not dm2.quiet_at(ft.now() + 0.51)  # no bridge
