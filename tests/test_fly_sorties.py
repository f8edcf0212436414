"""Sorties on the simulated fleet (issue 14, part 1), real MAVSDK over UDP on 127.0.0.1.

A two-vehicle mission split for a small battery (tests/sortie_helpers.py) flies sortie 1, lands
every vehicle and waits in SWAP; a resume with a battery below the next sortie's need is refused
by the preflight (the mission stays in SWAP), a resume after the swap flies sortie 2; the capture
manifest numbers both sorties' captures in one sequence on one mission clock. A vehicle whose
live battery falls more than the margin below the model makes the fleet return early.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, tolerances, wait_for
from sortie_helpers import split_looped

from daemon.cli.processes import free_udp_base
from fleet.mission import FleetMission
from planner.params import BatteryParams


def _kinds(m: FleetMission) -> list[str]:
    return [e.kind for e in m.events]


@pytest.mark.slow
def test_two_sorties_with_swap_and_resume() -> None:
    _, plan = split_looped()
    assert plan.sorties is not None and len(plan.sorties) == 2
    n_caps = sum(len(v.captures) for s in plan.sorties for v in s.vehicles)
    base = free_udp_base(2)
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(2, base), tolerances(), safety())

        async def main() -> Any:
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            try:
                assert await wait_for(lambda: m.phase == "swap" or task.done(), 120.0)
                assert m.phase == "swap", (m.phase, _kinds(m)[-10:])
                assert all(not sim.vehicle(v).true_state().armed for v in ("uav1", "uav2"))
                assert len(m.sorties.figures) == 1
                # not swapped: uav1's battery is below what sortie 2 needs -> stays in SWAP
                sim.vehicle("uav1").low_battery(40.0)
                assert await wait_for(lambda: m.vehicles["uav1"].battery_pct < 50.0, 10.0)
                n_fail = _kinds(m).count("preflight_failed")
                m.resume()
                assert await wait_for(lambda: _kinds(m).count("preflight_failed") > n_fail,
                                      30.0)
                assert await wait_for(lambda: m.phase == "swap", 5.0)
                ev = [e for e in m.events if e.kind == "preflight_failed"][-1]
                assert "uav1" in ev.message and "needs more battery" in ev.message
                sim.vehicle("uav1").low_battery(100.0)  # the swap
                assert await wait_for(lambda: m.vehicles["uav1"].battery_pct > 90.0, 10.0)
                m.resume()
                return await asyncio.wait_for(task, 120.0)
            finally:
                if not task.done():
                    task.cancel()
                await m.close()

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values()), res
    assert res.success and res.captures_taken == res.captures_planned == n_caps
    assert [f["sortie"] for f in res.sorties] == [1, 2] and res.sorties_planned == 2
    assert [f["captures_taken"] for f in res.sorties] == [
        sum(len(v.captures) for v in s.vehicles) for s in plan.sorties]
    rows = m.captures.manifest
    assert [r["index"] for r in rows] == list(range(n_caps))
    d1 = res.sorties[0]["duration_s"]
    late = [r for r in rows if r["mission_time_s"] > d1]  # sortie 2's, on the same clock
    assert len(late) == res.sorties[1]["captures_taken"]
    assert all(abs(r["mission_time_s"] - r["planned_time_s"]) < 0.3 for r in rows)
    kinds = _kinds(m)
    assert kinds.count("swap") == 1 and kinds.count("takeoff") == 2


@pytest.mark.slow
def test_battery_below_the_model_returns_early() -> None:
    plan, _ = split_looped()  # one flight, planned for a 10 Wh battery (fits)
    params = dict(plan.params)
    params["battery"] = BatteryParams(capacity_wh=10.0, live_margin_pct=10.0).model_dump()
    plan.params = params
    base = free_udp_base(2)
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(2, base), tolerances(), safety())

        async def main() -> Any:
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            try:
                assert await wait_for(lambda: m.phase == "executing" or task.done(), 60.0)
                assert await wait_for(lambda: m.clock.mission_time_s > 3.0, 10.0)
                sim.vehicle("uav2").low_battery(60.0)  # far below the model's ~95 %
                return await asyncio.wait_for(task, 90.0)
            finally:
                if not task.done():
                    task.cancel()
                await m.close()

        res = asyncio.run(main())
    ev = next(e for e in m.events if e.kind == "battery_below_plan")
    assert ev.vehicle_id == "uav2" and ev.data["planned_pct"] > 85.0
    assert "returning" in [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert res.phase == "landed" and all(res.landed.values())
    assert res.captures_taken < res.captures_planned  # the rest of the mission was not flown
    assert not res.success


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
