"""Fault tests against the simulated fleet over real MAVSDK UDP on 127.0.0.1.

Each test uses its own port range (base ports 15200, 15210, ...).
"""

from __future__ import annotations

import asyncio
import sys
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.errors import ConnectionFailed
from fleet.mission import FleetMission, FlightEvent
from fleet.safety import pairwise_separation
from fleet.sim import Px4Mode, SimFleet, sim_specs_for

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import (
    FAST_SIM,
    fleet_for,
    launch_points,
    safety,
    sim_for,
    synthetic_plan,
    tolerances,
    wait_for,
)


def _kinds(m: FleetMission) -> list[str]:
    return [e.kind for e in m.events]


def _first(m: FleetMission, kind: str) -> FlightEvent | None:
    return next((e for e in m.events if e.kind == kind), None)


async def _start(m: FleetMission) -> asyncio.Task[Any]:
    await m.connect()
    await m.preflight()
    task = asyncio.create_task(m.run())
    assert await wait_for(lambda: m.phase == "executing" or task.done(), 60.0)
    assert m.phase == "executing", m.phase
    return task


async def _land_and_finish(m: FleetMission, task: asyncio.Task[Any]) -> Any:
    await m.land()
    res = await asyncio.wait_for(task, 90.0)
    await m.close()
    return res


def test_vehicle_that_never_answers_is_named_and_nobody_takes_off() -> None:
    plan = synthetic_plan(3)
    specs = sim_specs_for(launch_points(plan), plan.origin)[:2]  # uav3 is missing
    with SimFleet(specs, base_port=15200, params=FAST_SIM) as sim:
        m = FleetMission(plan, fleet_for(3, 15200), tolerances(connect_timeout_s=3.0),
                         safety())

        async def main() -> None:
            with pytest.raises(ConnectionFailed) as exc:
                await m.connect()
            assert exc.value.vehicle_id == "uav3"
            assert "uav3" in str(exc.value) and "127.0.0.1:15202" in str(exc.value)
            await m.close()

        asyncio.run(main())
        time.sleep(0.5)
        assert not any(sim.vehicle(i).true_state().armed for i in (1, 2))
        assert m.phase == "failed"


def test_wrong_system_id_is_an_error() -> None:
    plan = synthetic_plan(1)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    from dataclasses import replace
    with SimFleet([replace(specs[0], system_id=7)], base_port=15205, params=FAST_SIM):
        m = FleetMission(plan, fleet_for(1, 15205), tolerances(connect_timeout_s=5.0),
                         safety())

        async def main() -> None:
            with pytest.raises(ConnectionFailed, match="system id 7, expected 1"):
                await m.connect()
            await m.close()

        asyncio.run(main())


@pytest.mark.slow
def test_link_drop_and_operator_switch_pause_the_fleet() -> None:
    plan = synthetic_plan(3)
    with sim_for(plan, 15210) as sim:
        m = FleetMission(plan, fleet_for(3, 15210), tolerances(), safety())

        async def main() -> Any:
            task = await _start(m)
            await asyncio.sleep(2.0)
            t_drop = time.monotonic()
            sim.vehicle("uav1").link_drop(3.0)
            assert await wait_for(lambda: _first(m, "link_lost") is not None, 4.0)
            ev = _first(m, "link_lost")
            assert ev is not None and ev.vehicle_id == "uav1"
            # lost = no heartbeat (1 Hz) for 1.5 s: 0.5-1.5 s after the drop, + monitor period
            assert 0.4 <= ev.data["mono_s"] - t_drop <= 2.2
            assert m.phase == "paused" and m.clock.paused
            assert await wait_for(lambda: m.clock.stopped, 5.0)
            # an operator takes uav2: it is left alone, never forced back to offboard
            sim.vehicle("uav2").operator_mode("POSCTL")
            assert await wait_for(lambda: any(e.kind == "left_offboard" and
                                              e.vehicle_id == "uav2" for e in m.events), 3.0)
            await asyncio.sleep(2.0)
            assert sim.vehicle("uav2").true_state().mode is Px4Mode.POSCTL
            with pytest.raises(Exception, match="cannot resume"):
                m.resume()
            sim.vehicle("uav2").operator_mode("LAND")  # the pilot lands it
            return await _land_and_finish(m, task)

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values()), res
    assert not res.success or res.captures_taken == res.captures_planned
    assert "link_regained" in _kinds(m)


@pytest.mark.slow
def test_gps_loss_pauses_then_abort_returns_and_lands() -> None:
    """GPS loss pauses the fleet; uav2's own failsafe lands it. abort() holds, flies uav1's
    planned return legs to above its launch point and lands it. uav2 has no camera (config):
    virtual captures and one warning."""
    plan = synthetic_plan(2)
    fleet = fleet_for(2, 15220)
    fleet = fleet.model_copy(update={"vehicles": [
        fleet.vehicles[0], fleet.vehicles[1].model_copy(update={"has_camera": False})]})
    with sim_for(plan, 15220) as sim:
        m = FleetMission(plan, fleet, tolerances(), safety())

        async def main() -> Any:
            task = await _start(m)
            await asyncio.sleep(1.5)
            sim.vehicle("uav2").gps_loss(True, duration_s=20.0)
            assert await wait_for(lambda: _first(m, "gps_lost") is not None, 3.0)
            ev = _first(m, "gps_lost")
            assert ev is not None and ev.vehicle_id == "uav2" and ev.data["action"] == "pause"
            assert m.phase == "paused"
            await asyncio.sleep(1.0)
            await m.abort()
            assert m.phase in ("returning", "landing")
            res = await asyncio.wait_for(task, 120.0)
            await m.close()
            return res

        res = asyncio.run(main())
        home1 = sim.vehicle("uav1").true_state()
    assert res.phase == "aborted" and all(res.landed.values())
    assert "return" in _kinds(m) and "hold" in _kinds(m)
    launch = plan.vehicles[0].launch_enu
    from planner.frames import geodetic_to_enu
    landed_at = geodetic_to_enu(home1.lla, plan.origin)
    assert np.linalg.norm(landed_at[:2] - launch[:2]) < 2.0  # returned above its launch point
    virt = [e for e in m.events if e.kind == "virtual_camera"]
    assert [e.vehicle_id for e in virt] == ["uav2"]


def test_preflight_reports_every_failing_reason_and_sets_failsafes() -> None:
    from dataclasses import replace

    from fleet.errors import PreflightFailed
    plan = synthetic_plan(2)
    specs = sim_specs_for(launch_points(plan), plan.origin)
    # uav1: battery low; uav2 stands 10 m from its launch point
    specs[0] = replace(specs[0], battery_pct=20.0)
    moved = sim_specs_for(launch_points(plan) + np.array([10.0, 0, 0]), plan.origin)[1]
    specs[1] = moved
    with SimFleet(specs, base_port=15260, params=FAST_SIM) as sim:
        sim.vehicle("uav1").set_param("COM_OF_LOSS_T", 5.0)  # a vehicle with a long timeout
        m = FleetMission(plan, fleet_for(2, 15260), tolerances(), safety())

        async def main() -> None:
            await m.connect()
            with pytest.raises(PreflightFailed) as exc:
                await m.preflight()
            f = exc.value.failures
            assert set(f) == {"uav1", "uav2"}
            assert any("battery 20 %" in r for r in f["uav1"])
            assert any("10.0 m from the plan's launch point" in r for r in f["uav2"])
            assert all("battery" not in r for r in f["uav2"])
            await m.close()

        asyncio.run(main())
        for vid in ("uav1", "uav2"):
            store = sim.vehicle(vid).store
            assert store.get("COM_OBL_RC_ACT") == 5
            assert int(store.get("COM_RCL_EXCEPT")) & 4
            assert store.get("NAV_DLL_ACT") == 1
            assert store.get("COM_OF_LOSS_T") == pytest.approx(1.0)  # frozen ground: Hold
            assert not sim.vehicle(vid).true_state().armed


@pytest.mark.slow
def test_event_loop_stall_holds_then_resume_then_drift_pauses() -> None:
    plan = synthetic_plan(2)
    with sim_for(plan, 15230) as sim:
        m = FleetMission(plan, fleet_for(2, 15230), tolerances(), safety())
        hold_at: dict[str, float] = {}
        stop = threading.Event()

        def watch() -> None:  # ground truth, outside the event loop
            while not stop.is_set():
                for vid in ("uav1", "uav2"):
                    if vid not in hold_at and sim.vehicle(vid).true_state().mode is Px4Mode.LOITER:
                        hold_at[vid] = time.monotonic()
                time.sleep(0.01)

        async def main() -> Any:
            task = await _start(m)
            await asyncio.sleep(2.5)
            th = threading.Thread(target=watch, daemon=True)
            th.start()
            t_stall = time.monotonic()
            time.sleep(1.5)  # the event loop stalls
            await asyncio.sleep(0.3)
            stop.set()
            th.join()
            assert set(hold_at) == {"uav1", "uav2"}, hold_at
            worst = max(hold_at.values()) - t_stall
            print(f"dead-man: both vehicles in Hold {worst:.3f} s after the stall start")
            assert worst <= 0.5 + 0.5 + 0.3, worst  # stall threshold + 0.5 s (+ load slack)
            assert _first(m, "deadman") is not None and m.phase == "paused"
            # resume: offboard re-entered (stream first), the clock ramps back
            m.resume()
            assert await wait_for(lambda: m.phase == "executing" and m.clock.rate > 0.5, 10.0)
            # drift uav1 (east) towards uav2, 20 m east of it
            seen: list[float] = []

            async def observe() -> None:
                warn = m.safety.d_safe_m + m.safety.separation_margin_m
                while not seen:
                    s = m.samples()
                    if len(s) == 2:
                        pos = np.array([x.pos_enu for x in s.values()])
                        vel = np.array([x.vel_enu for x in s.values()])
                        d, dp, _ = pairwise_separation(pos, vel, m.safety.prediction_horizon_s)
                        if min(d[0, 1], dp[0, 1]) < warn:
                            seen.append(time.monotonic())
                    await asyncio.sleep(0.005)

            obs = asyncio.create_task(observe())
            sim.vehicle("uav1").drift((0.0, 3.0, 0.0))
            assert await wait_for(lambda: _first(m, "separation_warning") is not None, 15.0)
            await asyncio.wait_for(obs, 1.0)
            ev = _first(m, "separation_warning")
            assert ev is not None and set(ev.data["vehicles"]) == {"uav1", "uav2"}
            latency = ev.data["mono_s"] - seen[0]
            print(f"separation pause {latency * 1e3:.0f} ms after visible in telemetry")
            assert latency <= 0.3, latency  # target 0.2 s (bench), slack for a loaded machine
            assert m.clock.paused
            # it keeps drifting: under d_safe every vehicle is held
            assert await wait_for(lambda: _first(m, "separation_violation") is not None, 10.0)
            sim.vehicle("uav1").drift((0.0, 0.0, 0.0))
            assert await wait_for(lambda: all(
                sim.vehicle(v).true_state().mode is Px4Mode.LOITER for v in ("uav1", "uav2")),
                1.0)
            return await _land_and_finish(m, task)

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values())
    assert res.min_separation_m < 5.0
