"""The setpoint thread's sends: the GIL-held MAVSDK call (fleet.link.offboard_direct) and the
thread's scheduling class (fleet.stream.thread_priority).

One simulated vehicle over real MAVSDK UDP: a setpoint packed before and sent with the GIL held
reaches the autopilot exactly as the binding's own call sends it (same float32 values), bound
before the call too (``bind_packed``: refused once the link closed). The
priority tests ask the kernel what the thread got, so they hold with and without the privilege
to raise it (refused: the thread must be left at its normal class)."""

from __future__ import annotations

import asyncio
import os
import sys
import threading
from pathlib import Path

import numpy as np
import pytest

from fleet.errors import ConnectionFailed
from fleet.link import pack
from fleet.mission import FleetMission
from fleet.stream import raise_other_threads, raise_thread_priority, restore_other_threads

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from sim_helpers import free_base_port, wait_for

pytestmark = pytest.mark.skipif(not hasattr(os, "sched_getscheduler"), reason="Linux only")


def test_packed_setpoint_sent_with_the_gil_held_arrives_like_the_bindings_call() -> None:
    plan = synthetic_plan(1, base_alt_m=2.0, n_captures=1)
    base = free_base_port(1)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        m = FleetMission(plan, fleet_for(1, base), tolerances(setpoint_send_gil_held=True),
                         safety())
        ap = sim.vehicle("uav1").ap

        async def main() -> list[np.ndarray]:
            await m.connect()
            v = m.vehicles["uav1"]
            got = []
            try:
                gen = m.generators["uav1"]
                for k, (pos_enu, send) in enumerate((
                        (np.array([1.25, -2.5, 3.0]), lambda sp: v.send_packed(pack(sp))),
                        # bound before (the prepared round's send_whole): the same datagram
                        (np.array([2.5, 1.5, 4.0]), lambda sp: v.bind_packed(pack(sp))()),
                        (np.array([-4.0, 0.5, 6.0]), v.send_setpoint))):
                    sp = gen.hold_at(pos_enu, 0.3 * (k + 1))
                    send(sp)
                    assert v.setpoints_sent == k + 1
                    want_ned = sp.pos_ned.astype(np.float32)
                    await wait_for(sim, lambda want_ned=want_ned: ap.offboard_sp is not None
                                   and np.allclose(ap.offboard_sp.pos_ned, want_ned, atol=1e-5),
                                   10.0, "the setpoint")
                    got.append(np.r_[ap.offboard_sp.pos_ned, ap.offboard_sp.yaw_rad,
                                     np.float32(sp.yaw_deg)])
                stale = v.bind_packed(pack(gen.hold_at(np.zeros(3), 0.0)))
            finally:
                await m.close()
            with pytest.raises(ConnectionFailed):  # bound, then the link closed: refused
                stale()
            return got

        got = asyncio.run(main())
    assert len(got) == 3
    for row in got:  # the yaw as the binding's float32 degrees, in radians
        assert row[3] == pytest.approx(np.radians(row[4]), abs=1e-6)


def _in_thread(fn):  # type: ignore[no-untyped-def]
    out: list[object] = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join(10.0)
    return out[0]


def test_real_time_class_is_what_the_kernel_reports_or_refused_and_left_normal() -> None:
    def ask() -> tuple[str, int, int]:
        got = raise_thread_priority("fifo", 7, fallback_nice=None)
        policy = os.sched_getscheduler(0) & ~getattr(os, "SCHED_RESET_ON_FORK", 0)
        return got, policy, os.sched_getparam(0).sched_priority

    got, policy, prio = _in_thread(ask)
    if got.startswith("SCHED_FIFO"):
        assert (got, policy, prio) == ("SCHED_FIFO 7", os.SCHED_FIFO, 7)
    else:  # no privilege: refused, and the thread is as it was
        assert got.startswith("normal (SCHED_FIFO 7 refused") and policy == os.SCHED_OTHER
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # the caller's thread: untouched
    assert _in_thread(lambda: raise_thread_priority("normal")) == "normal"
    with pytest.raises(ValueError, match="priority"):
        raise_thread_priority("rr", 0)


def test_other_threads_raised_and_restored_but_not_the_skipped_one() -> None:
    stop = threading.Event()
    started = threading.Event()
    tids: list[int] = []

    def idle() -> None:
        tids.append(threading.get_native_id())
        started.set()
        stop.wait(30.0)

    t = threading.Thread(target=idle)
    t.start()
    try:
        assert started.wait(10.0)
        me = threading.get_native_id()
        raised = raise_other_threads(5, {me})
        assert me not in raised and os.sched_getscheduler(me) == os.SCHED_OTHER
        if raised:  # permitted: the idle thread is SCHED_RR 5 until restored
            reset = getattr(os, "SCHED_RESET_ON_FORK", 0)
            assert tids[0] in raised and os.sched_getscheduler(tids[0]) & ~reset == os.SCHED_RR
            assert os.sched_getparam(tids[0]).sched_priority == 5
        assert restore_other_threads(5, set()) == len(raised)
        assert os.sched_getscheduler(tids[0]) == os.SCHED_OTHER
    finally:
        stop.set()
        t.join(10.0)
