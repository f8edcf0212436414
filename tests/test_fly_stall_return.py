"""A ground-process stall does not strand the fleet (issue 10).

One simulated vehicle over real MAVSDK UDP on 127.0.0.1 flies its plan. The event loop stalls
while executing: the mission pauses, and the operator's resume first flies a leg back onto the
planned position (the vehicle was carried past it by its last setpoint), not a step back. Then
the operator asks for the planned return, and during the return legs the event loop stalls
(a blocking call on it) longer than ``deadman_stall_s``: the dead-man holds the vehicle. The
safe end must not wait for an operator resume: the return legs continue after the stall and
the vehicle lands at its launch point, disarmed, the mission ``landed``. Before the first
stall a short one (less than ``deadman_stall_s``) must not pause anything: the dead-man
thread streams fresh setpoints meanwhile (tests/test_fly_stall_bridge.py).
"""

from __future__ import annotations

import asyncio
import sys
import time
from pathlib import Path

import numpy as np

from fleet.mission import FleetMission
from planner.frames import geodetic_to_enu

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, synthetic_plan, tolerances, wait_for
from sim_helpers import free_base_port
from test_fly_stall_bridge import SetpointSpy, short_stall_moves_setpoints


def test_stall_during_return_legs_continues_them_and_lands() -> None:
    plan = synthetic_plan(1, base_alt_m=2.0, stagger_m=1.0, side_m=8.0, n_captures=1)
    base = free_base_port(1)
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(1, base), tolerances(rejoin_tolerance_m=0.3), safety(
            d_safe_m=2.0, separation_margin_m=0.4))

        async def main() -> None:
            spy = SetpointSpy(sim.vehicle("uav1").ap)
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            try:
                assert await wait_for(lambda: task.done() or (
                    m.phase == "executing" and m.mission_time_s > 0.5), 60.0), m.phase
                # a short stall (< deadman_stall_s): the dead-man thread streams fresh
                # setpoints meanwhile (issue 11), the mission goes on
                assert await wait_for(lambda: task.done() or m.mission_time_s > 1.0, 10.0)
                short_stall_moves_setpoints(m, spy)
                assert await wait_for(lambda: task.done() or m.mission_time_s > 2.0, 10.0)
                assert m.phase == "executing" and not any(
                    e.kind in ("deadman", "deadman_stall") for e in m.events), m.phase
                # a stall while executing: paused; the resume flies a leg back onto the plan
                assert await wait_for(lambda: task.done() or m.mission_time_s > 3.0, 30.0)
                time.sleep(m.tol.deadman_stall_s + 0.7)  # the event loop stalls
                assert await wait_for(lambda: task.done() or (m.phase == "paused" and any(
                    e.kind == "deadman" for e in m.events)), 10.0), m.phase
                m.resume()
                assert await wait_for(lambda: task.done() or m.phase == "executing", 20.0)
                rejoin = [e for e in m.events if e.kind == "rejoin"]
                assert rejoin and rejoin[0].data["vehicles"] == ["uav1"], "; ".join(
                    [e.message for e in m.events if e.kind != "status_text"][-12:])
                assert rejoin[0].data["leg_m"]["uav1"] > m.tol.rejoin_tolerance_m
                await m.return_home()
                assert await wait_for(lambda: task.done() or (
                    m.return_clock is not None and m.return_clock.mission_time_s > 1.0), 30.0)
                assert not task.done(), m.phase
                time.sleep(m.tol.deadman_stall_s + 0.7)  # the event loop stalls
                assert await wait_for(lambda: task.done() or any(
                    e.kind == "deadman_stall" for e in m.events), 10.0)
                await asyncio.wait_for(task, 60.0)
            finally:
                if not task.done():
                    task.cancel()
                    await asyncio.gather(task, return_exceptions=True)
                await m.close()

        asyncio.run(main())
        kinds = [e.kind for e in m.events]
        assert "deadman_stall" in kinds, kinds
        assert "return_continued" in kinds, [e.message for e in m.events][-10:]
        assert m.phase == "landed", (m.phase, [e.message for e in m.events][-10:])
        st = sim.vehicle("uav1").true_state()
        assert not st.armed and not st.in_air, st
        at = geodetic_to_enu(st.lla, plan.origin)
        assert np.linalg.norm(at[:2] - plan.vehicles[0].launch_enu[:2]) < 2.0, at
