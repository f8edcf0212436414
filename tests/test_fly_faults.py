"""Fault tests against the simulated fleet over real MAVSDK UDP on 127.0.0.1: what only a real
run shows. A URL nobody answers on and a wrong system id (MAVSDK's discovery), a link lost by
blocking its UDP traffic (MAVSDK's own link watch and its command timeouts), an event-loop stall
(the dead-man thread's fresh setpoints and its Hold through MAVSDK's synchronous plugins while
the loop is blocked). The mission logic of these faults (and GPS loss, low battery, operator
switches, separation breaches, pause / resume, abort) runs in virtual time in
tests/test_vt_faults.py and tests/test_vt_mission.py.

Each test uses its own free port range (tests/sim_helpers.free_base_port).
"""

from __future__ import annotations

import asyncio
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from fleet.errors import ConnectionFailed
from fleet.mission import FleetMission, FlightEvent, recorded_steps
from fleet.sim import Px4Mode, SimFleet, sim_specs_for

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import (
    FAST_SIM,
    QUICK_SIM,
    fleet_for,
    fly_for,
    launch_points,
    safety,
    sim_for,
    synthetic_plan,
    tolerances,
    wait_for,
)
from sim_helpers import GUARD_SCALE, free_base_port
from test_fly_stall_bridge import SetpointSpy, short_stall_moves_setpoints


def _kinds(m: FleetMission) -> list[str]:
    return [e.kind for e in m.events]


def _first(m: FleetMission, kind: str) -> FlightEvent | None:
    return next((e for e in m.events if e.kind == kind), None)


async def _start(m: FleetMission) -> asyncio.Task[Any]:
    await m.connect()
    await m.preflight()
    task = asyncio.create_task(m.run())
    # (x GUARD_SCALE)
    assert await wait_for(m, lambda: m.phase == "executing" or task.done(), 60.0)
    assert m.phase == "executing", m.phase
    return task


async def _land_and_finish(m: FleetMission, task: asyncio.Task[Any]) -> Any:
    await m.land()
    res = await asyncio.wait_for(task, GUARD_SCALE * 90.0)
    await m.close()
    return res


def test_vehicle_that_never_answers_is_named_and_nobody_takes_off() -> None:
    plan = synthetic_plan(3)
    specs = sim_specs_for(launch_points(plan), plan.origin)[:2]  # uav3 is missing
    base = free_base_port(3)
    with SimFleet(specs, base_port=base, params=FAST_SIM) as sim:
        m = FleetMission(plan, fleet_for(3, base), tolerances(connect_timeout_s=3.0),
                         safety())

        async def main() -> None:
            with pytest.raises(ConnectionFailed) as exc:
                await m.connect()
            assert exc.value.vehicle_id == "uav3"
            assert "uav3" in str(exc.value) and f"127.0.0.1:{base + 2}" in str(exc.value)
            await m.close()

        asyncio.run(main())
        # (an arm command is answered after the simulator armed: none can still be on its way)
        assert not any(sim.vehicle(i).true_state().armed for i in (1, 2))
        assert m.phase == "failed"


def test_wrong_system_id_is_an_error() -> None:
    plan = synthetic_plan(1)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    from dataclasses import replace
    base = free_base_port(1)
    with SimFleet([replace(specs[0], system_id=7)], base_port=base, params=FAST_SIM):
        m = FleetMission(plan, fleet_for(1, base), tolerances(connect_timeout_s=5.0),
                         safety())

        async def main() -> None:
            with pytest.raises(ConnectionFailed, match="system id 7, expected 1"):
                await m.connect()
            await m.close()

        asyncio.run(main())


@pytest.mark.slow
def test_link_drop_pauses_the_fleet_and_the_link_comes_back() -> None:
    plan = synthetic_plan(3)
    base = free_base_port(3)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        m = FleetMission(plan, fleet_for(3, base), tolerances(), safety())

        async def main() -> Any:
            task = await _start(m)
            await fly_for(m, 2.0)
            sim.vehicle("uav1").link_drop(3.0)  # no UDP in either direction
            assert await wait_for(m, lambda: _first(m, "link_lost") is not None, 10.0)
            ev = _first(m, "link_lost")
            assert ev is not None and ev.vehicle_id == "uav1"
            assert m.phase == "paused" and m.clock.paused
            assert await wait_for(m, lambda: m.clock.stopped, 10.0)
            assert await wait_for(m, lambda: _first(m, "link_regained") is not None,
                                  15.0)
            return await _land_and_finish(m, task)

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values()), res
    assert "link_regained" in _kinds(m)
    # the single-autopilot watch in flight (fleet.mission.flight_watch): the 3 s gap in uav1's
    # reports is one long step, not an impossible one
    assert "duplicate_autopilot" not in _kinds(m)
    steps = recorded_steps(m)
    assert all(n >= 50 and back == jumps == 0 for n, back, jumps in steps.values()), steps


@pytest.mark.slow
def test_event_loop_stalls_bridge_then_hold_through_the_deadman_thread() -> None:
    """A short stall (< deadman_stall_s): the dead-man thread streams fresh setpoints and the
    mission goes on; a long one: the thread holds both vehicles while the loop is still blocked
    (ground truth, watched outside the loop); resume re-enters offboard and the fleet lands."""
    plan = synthetic_plan(2)
    base = free_base_port(2)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        # a 2 s threshold (not 0.5 s): the short stall (0.6 x) then spans ~20 setpoint rounds,
        # so a busy machine's starved setpoint thread still gets its >= 2 out (1 of the ~4 of
        # a 0.3 s stall did, beside two busy loops at load ~18)
        m = FleetMission(plan, fleet_for(2, base), tolerances(deadman_stall_s=2.0), safety())
        held_in_stall: set[str] = set()
        stalled = threading.Event()
        stop = threading.Event()

        def watch() -> None:  # ground truth, outside the event loop, after every sim pass
            def look() -> bool:
                if stalled.is_set():
                    held_in_stall.update(vid for vid in ("uav1", "uav2") if sim.vehicle(
                        vid).true_state().mode is Px4Mode.LOITER)
                return stop.is_set()

            sim.wait_until(look, GUARD_SCALE * 120.0)

        async def main() -> Any:
            spy = SetpointSpy(sim.vehicle("uav1").ap)
            task = await _start(m)
            await fly_for(m, 1.0)
            short_stall_moves_setpoints(m, spy)
            await fly_for(m, 1.0)
            assert m.phase == "executing" and _first(m, "deadman") is None
            th = threading.Thread(target=watch, daemon=True)
            th.start()
            stalled.set()
            time.sleep(m.tol.deadman_stall_s + 1.0)  # the event loop stalls
            stalled.clear()
            stop.set()
            th.join()
            assert held_in_stall == {"uav1", "uav2"}, held_in_stall  # held during the stall
            assert await wait_for(m, lambda: _first(m, "deadman") is not None, 10.0)
            assert m.phase == "paused"
            m.resume()
            assert await wait_for(m, lambda: m.phase == "executing" and m.clock.rate > 0.5,
                                  20.0)
            return await _land_and_finish(m, task)

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values())
