"""Sorties on the simulated fleet (issue 14, part 1), real MAVSDK over UDP on 127.0.0.1.

A two-vehicle mission split for a small battery (tests/sortie_helpers.py) flies sortie 1, lands
every vehicle and waits in SWAP; a resume with a battery below the next sortie's need is refused
by the preflight (the mission stays in SWAP), a resume after the swap flies sortie 2; the capture
manifest numbers both sorties' captures in one sequence on one mission clock. A vehicle whose
live battery falls more than the margin below the model returns alone, early, on a planned path,
while the other flies on (fleet.mission.battery_return).
"""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, tolerances, wait_for
from sortie_helpers import split_looped

from daemon.cli.processes import free_udp_base
from daemon.errors import CommandRejected
from daemon.reports import build_report
from daemon.reports.sortie_rows import sortie_rows
from daemon.service import drop_command
from fleet.errors import CommandFailed
from fleet.mission import FleetMission, LocalReplanner, MissionRecorder, dropout
from planner.frames import geodetic_to_enu
from planner.io import write_plan
from planner.params import BatteryParams


def _kinds(m: FleetMission) -> list[str]:
    return [e.kind for e in m.events]


@pytest.mark.slow
def test_two_sorties_with_swap_and_resume(tmp_path: Path) -> None:
    _, plan = split_looped()
    assert plan.sorties is not None and len(plan.sorties) == 2
    n_caps = sum(len(v.captures) for s in plan.sorties for v in s.vehicles)
    base = free_udp_base(2)
    rec = MissionRecorder.create(tmp_path, "sorties")
    write_plan(plan, rec.dir / "plan.json")
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(2, base), tolerances(), safety(), rec)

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
    # the report's sortie rows (daemon.reports.sortie_rows): from the recorded events
    rec.finish({"outcome": res.phase})
    build_report(rec.dir, rlm=False)
    page = (rec.dir / "report.html").read_text()
    assert "<h2>Sorties (2)</h2>" in page
    rows = sortie_rows([json.loads(line) for line in
                        (rec.dir / "events.jsonl").read_text().splitlines()])
    assert [r[0] for r in rows[1:]] == ["1", "2"] and rows[1][1] == "uav1, uav2"
    f1, f2 = res.sorties
    assert float(rows[1][3]) == pytest.approx(f1["mission_clock_end_s"], abs=0.05)
    assert float(rows[2][2]) == pytest.approx(float(rows[1][3]), abs=0.05)  # one clock
    assert rows[1][4] == f"{f1['captures_taken']} / {f1['captures_planned']}"
    assert float(rows[1][6]) >= 1.0 and rows[2][6] == "-"  # the swap, then none
    assert "uav1 " in rows[1][5] and "(" in rows[1][5]  # used (planned) per vehicle
    assert f1["battery_planned_pct"]["uav1"] > 0 and f2["battery_pct_start"]["uav1"] > 90.0


@pytest.mark.slow
def test_battery_below_the_model_returns_that_vehicle_alone() -> None:
    """uav2's battery falls far below the model: uav2 alone flies its planned return (climb,
    level above the other's plan, descend over its launch point) and lands there while uav1
    flies its whole plan; no re-planner here, so an event says its tasks are not re-planned."""
    plan, _ = split_looped()  # one flight, planned for a 10 Wh battery (fits)
    params = dict(plan.params)
    params["battery"] = BatteryParams(capacity_wh=10.0, live_margin_pct=10.0).model_dump()
    plan.params = params
    base = free_udp_base(2)
    true_pos: list[np.ndarray] = []
    with sim_for(plan, base) as sim:
        # the dead-man is not under test here (a 0.5 s loop stall on this shared machine
        # holds the fleet until an operator resumes)
        m = FleetMission(plan, fleet_for(2, base), tolerances(deadman_stall_s=2.0), safety())

        async def sample() -> None:
            while True:
                true_pos.append(np.array([geodetic_to_enu(np.asarray(
                    sim.vehicle(v).true_state().lla), plan.origin) for v in ("uav1", "uav2")]))
                await asyncio.sleep(0.05)

        async def main() -> Any:
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            sampler = asyncio.create_task(sample())
            try:
                assert await wait_for(lambda: m.phase == "executing" or task.done(), 60.0)
                assert await wait_for(lambda: m.clock.mission_time_s > 3.0, 10.0)
                sim.vehicle("uav2").low_battery(60.0)  # far below the model's ~95 %

                def homing() -> bool:  # the status says so while it flies home
                    d = m.snapshot().get("dropout") or {}
                    return (d.get("battery_returns") or {}).get("uav2", {}).get(
                        "state") == "returning" and d["dropped"]["uav2"]["reason"] == \
                        "battery below plan"

                assert await wait_for(lambda: homing() or task.done(), 30.0)
                assert homing(), m.snapshot().get("dropout")
                return await asyncio.wait_for(task, 120.0)
            finally:
                sampler.cancel()
                if not task.done():
                    task.cancel()
                await m.close()

        res = asyncio.run(main())
    ev = {e.kind: e for e in reversed(m.events)}
    below = ev["battery_below_plan"]
    assert below.vehicle_id == "uav2" and below.data["planned_pct"] > 85.0 and below.data["alone"]
    home = ev["battery_return"]
    assert home.vehicle_id == "uav2" and home.data["separated"] and home.data["captures_left"] > 0
    assert ev["battery_return_landed"].data["launch_offset_m"] < 1.5
    assert "no re-planner" in ev["battery_return_no_replan"].data["reason"]
    # the others kept flying: no fleet-wide return, no pause; uav1 took all its captures
    phases = [e.data.get("phase") for e in m.events if e.kind == "phase"]
    assert "returning" not in phases and "paused" not in phases, phases
    assert m.captures.done("uav1") == len(plan.vehicle("uav1").captures)
    assert m.captures.done("uav2") < len(plan.vehicle("uav2").captures)
    assert res.phase == "landed" and all(res.landed.values())
    assert not res.success  # uav2's tasks were not flown
    # uav2 landed while uav1 still flew its plan
    t_home = ev["battery_return_landed"].t_s
    assert t_home < ev["plan_complete"].t_s
    d_min = min(float(np.linalg.norm(p[0] - p[1])) for p in true_pos)
    assert d_min >= m.safety.d_safe_m, d_min


def test_a_sortie_mission_refuses_a_dropout_and_says_why() -> None:
    """Re-planning the remaining sorties after a dropout is not built: ``drop`` is refused
    with the reason (fleet and daemon), and automatic dropouts stay off (the fleet pauses as
    without a re-planner); the same plan without sorties takes the drop request."""
    unsplit, plan = split_looped()
    tol = tolerances(dropout_link_timeout_s=2.0)
    m = FleetMission(plan, fleet_for(2, free_udp_base(2)), tol, safety())
    one = FleetMission(unsplit, fleet_for(2, free_udp_base(2)), tol, safety())
    m.replanner = LocalReplanner(plan)  # its worker process starts on the first re-plan only
    one.replanner = LocalReplanner(unsplit)
    try:
        with pytest.raises(CommandFailed) as err:
            m.drop("uav1")
        assert "split into sorties" in str(err.value) and "not supported" in str(err.value)
        assert not dropout.enabled(m) and not m.dropped
        with pytest.raises(CommandRejected) as rej:
            drop_command(m, "uav1", "operator", "EXECUTING")
        assert "split into sorties" in str(rej.value)
        assert dropout.enabled(one)
        with pytest.raises(CommandFailed) as err:  # refused for its phase only (not flying)
            one.drop("uav1")
        assert "phase" in str(err.value)
    finally:
        m.replanner.close()
        one.replanner.close()


if __name__ == "__main__":
    pytest.main([__file__, "-q"])
