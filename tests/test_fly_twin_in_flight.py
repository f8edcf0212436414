"""The single-autopilot guard in flight (fleet.mission.flight_watch) against the simulated fleet
over real MAVSDK UDP: a second autopilot with uav2's system id that starts talking mid-mission
(the ``duplicate`` fault, started at a mission time rather than a simulated time) is named, uav2
(with it) lands where it is and the others fly the planned return; no false alarm in flights
with GPS loss, wind and a drift (here) or a link loss (tests/test_fly_faults.py).

Each test uses its own free port range (tests/sim_helpers.free_base_port).
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from fleet.mission import FleetMission, recorded_steps
from fleet.sim import SimFleet, parse_fault

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances, wait_for
from sim_helpers import GUARD_SCALE, free_base_port


def _airborne(sim: SimFleet) -> dict[str, bool]:
    """Which simulated autopilots (the vehicles and the second ones) are armed or in the air."""
    return {f"{v.id}{' (second)' if v in sim.twins else ''}":
            v.true_state().armed or v.true_state().in_air for v in [*sim.vehicles, *sim.twins]}


def _final_enu(sim: SimFleet, m: FleetMission, vid: str) -> np.ndarray:
    """Where ``vid`` is now (plan ENU, the simulator's truth)."""
    n, e, _ = sim.vehicle(vid).true_state().pos_ned
    return np.asarray(m.launch_enu[vid], dtype=np.float64)[:2] + np.array([e, n])



@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_second_autopilot_starting_mid_mission_lands_its_vehicle_the_others_return() -> None:
    """uav2's twin (25 m east, on the ground) starts talking a third into the plan: the watch
    names uav2, which lands where it is (not at its launch point), the others are held and fly
    the planned return to their launch points (ABORTED), and every autopilot, the twin's
    included, ends disarmed on the ground. Fails without the in-flight watch (checked with
    single_autopilot_in_flight off: no event; the twin's HOLD heartbeats read as uav2 leaving
    offboard and the fleet stayed paused for the 60 s looked at)."""
    plan = synthetic_plan(3)
    base = free_base_port(3)
    tol = tolerances(health_timeout_s=30.0)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())

        async def main() -> Any:
            try:
                await m.connect()
                await m.preflight()
                run = asyncio.create_task(m.run())
                third = m.duration_s / 3
                assert await wait_for(m, lambda: m.mission_time_s >= third or run.done(), 90.0)
                assert m.phase == "executing", m.phase
                sim.start_duplicate(parse_fault("uav2:duplicate:0"))
                return await asyncio.wait_for(run, GUARD_SCALE * 150.0)
            finally:
                await m.close()

        res = asyncio.run(main())
        assert len(sim.twins) == 1
        assert not any(_airborne(sim).values()), _airborne(sim)
        dup = [e for e in m.events if e.kind == "duplicate_autopilot"]
        assert [e.vehicle_id for e in dup] == ["uav2"], [e.kind for e in m.events]
        ev = dup[0]
        # (the mixed telemetry may have paused the fleet first: the twin's HOLD heartbeats read
        # as uav2 leaving offboard)
        assert ev.data["in_flight"] and ev.data["landing"]
        assert ev.data["phase"] in ("executing", "paused")
        assert ev.data["evidence"]["system_id"] == 2 and "two autopilots" in ev.message
        assert "planned return" in ev.data["others"]
        # uav2 landed where it was when named (its column), not at its launch point
        ko_xy = np.array(ev.data["keepout"]["xy"])
        assert np.linalg.norm(_final_enu(sim, m, "uav2") - ko_xy) < 3.0
        assert np.linalg.norm(_final_enu(sim, m, "uav2") - m.launch_enu["uav2"][:2]) > 2.0
        # the others flew the planned return over its column and landed at their launch points
        ret = next(e for e in m.events if e.kind == "return")
        assert m.events.index(ret) > m.events.index(ev)
        for vid in ("uav1", "uav3"):
            assert np.linalg.norm(_final_enu(sim, m, vid) - m.launch_enu[vid][:2]) < 1.5, vid
        assert m.runs["uav2"].return_path is None
        assert all(p.waypoints[1][2] > ev.data["keepout"]["z_high_m"]
                   for p in (m.runs["uav1"].return_path, m.runs["uav3"].return_path)
                   if p is not None)
        assert m.fleet_snapshot().duplicate_autopilot.keys() == {"uav2"}
    assert res.phase == "aborted", res
    assert all(res.landed.values()), res


@pytest.mark.slow
@pytest.mark.timeout(240)
def test_no_false_alarm_in_flight_with_gps_loss_wind_and_drift() -> None:
    """A flight under the in-flight watch with wind (steady drag plus gusts) and an unseen drift
    on uav3, then uav1's GPS lost for 2 s late in the plan (the fleet pauses, uav1's autopilot
    lands it; once its fix is back everyone lands): no ``duplicate_autopilot``, and no
    impossible step in any vehicle's recording (the rule needs 5 in its window)."""
    plan = synthetic_plan(3)
    base = free_base_port(3)
    params = QUICK_SIM.model_copy(update={"wind_mean_ned_mps2": (0.4, -0.3, 0.0),
                                          "gust_std_mps2": 0.6})
    tol = tolerances(health_timeout_s=30.0)
    with sim_for(plan, base, params=params) as sim:
        m = FleetMission(plan, fleet_for(3, base), tol, safety())

        async def main() -> Any:
            try:
                await m.connect()
                await m.preflight()
                run = asyncio.create_task(m.run())
                assert await wait_for(m, lambda: m.mission_time_s >= 1.0 or run.done(), 90.0)
                parse_fault("uav3:drift:0:0.2,0.2,0").apply(sim.vehicle("uav3"))
                late = 0.7 * m.duration_s
                assert await wait_for(m, lambda: m.mission_time_s >= late or run.done(), 90.0)
                parse_fault("uav1:gps_loss:0:2").apply(sim.vehicle("uav1"))
                # the fleet pauses, uav1's autopilot lands it (PX4's failsafe); when its fix is
                # back the others are landed too
                assert await wait_for(m, lambda: any(e.kind == "gps_regained"
                                                     for e in m.events), 30.0)
                await m.land()
                return await asyncio.wait_for(run, GUARD_SCALE * 150.0)
            finally:
                await m.close()

        res = asyncio.run(main())
        assert not any(_airborne(sim).values()), _airborne(sim)
    kinds = [e.kind for e in m.events]
    assert "gps_lost" in kinds and "duplicate_autopilot" not in kinds, kinds
    steps = recorded_steps(m)
    for n, back, jumps in steps.values():
        assert n >= 100 and back == 0 and jumps == 0, steps
    assert res.phase == "landed" and all(res.landed.values()), res
