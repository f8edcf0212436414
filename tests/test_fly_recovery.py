"""fleet.mission.recovery.RecoveryMission against the simulated fleet over real MAVSDK UDP:
attaching to
vehicles that are all on the ground touches nothing (no arming, no preflight) and ends landed at
once; the per-vehicle report says where each one is."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path
from typing import Any

import pytest

from daemon.cli.processes import free_udp_base
from fleet.mission import FleetMission, RecoveryMission
from fleet.sim import SimFleet, parse_fault

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances


@pytest.mark.timeout(60)
def test_recovery_of_a_fleet_on_the_ground_ends_at_once_without_arming() -> None:
    plan = synthetic_plan(2)
    base = free_udp_base(2)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        m = RecoveryMission(plan, fleet_for(2, base), tolerances(), safety())

        async def main() -> Any:
            try:
                await m.connect()
                assert m.phase == "recovering"
                await m.preflight()
                return await asyncio.wait_for(m.run(), 30.0)
            finally:
                await m.close()

        res = asyncio.run(main())
        assert res.phase == "landed" and all(res.landed.values()), res
        assert set(m.recovered) == {"uav1", "uav2"}
        for vid, r in m.recovered.items():
            assert r["state"] == "on_ground" and r["connected"] and not r["armed"], (vid, r)
            assert r["pos_enu"] is not None
        kinds = [e.kind for e in m.events]
        assert "recovered" in kinds and "recovery_down" in kinds and "armed" not in kinds
        assert "preflight_ok" not in kinds
        for vid in ("uav1", "uav2"):
            st = sim.vehicle(vid).true_state()
            assert not st.armed and not st.in_air


@pytest.mark.timeout(60)
def test_a_vehicle_that_never_answers_is_left_out_and_not_reported_landed() -> None:
    plan = synthetic_plan(3)
    base = free_udp_base(3)
    with sim_for(synthetic_plan(2), base, params=QUICK_SIM):  # uav3's port: nobody there
        m = RecoveryMission(plan, fleet_for(3, base), tolerances(connect_timeout_s=2.0),
                            safety())

        async def main() -> Any:
            try:
                await m.connect()
                await m.preflight()
                return await asyncio.wait_for(m.run(), 30.0)
            finally:
                await m.close()

        res = asyncio.run(main())
    assert m.unreachable == {"uav3"}
    assert m.recovered["uav3"]["state"] == "not connected"
    assert res.landed == {"uav1": True, "uav2": True, "uav3": False}, res.landed
    # its state in the summary says so too (never "landed": nobody saw it land)
    assert res.vehicle_state["uav3"].startswith("not connected"), res.vehicle_state
    assert any(e.kind == "not_connected" and "uav3" in e.message for e in m.events)
    # the landing says who is confirmed down and who never answered (not "every vehicle")
    landed = [e for e in m.events if e.kind == "landed"]
    assert len(landed) == 1 and "every vehicle" not in landed[0].message, landed
    assert landed[0].data["confirmed_down"] == ["uav1", "uav2"], landed[0].data
    assert list(landed[0].data["not_confirmed"]) == ["uav3"], landed[0].data
    assert "uav3 not connected (never answered" in landed[0].message, landed[0].message


def test_reopened_mission_directory_appends_a_tagged_run(tmp_path: Path) -> None:
    from fleet.errors import FleetError
    from fleet.mission import MissionRecorder, find_unfinished

    rec = MissionRecorder.create(tmp_path, "m")
    rec.event({"kind": "phase", "message": "run 1"})
    rec.telemetry({"vehicle_id": "uav1", "t_s": 1.0})
    rec.capture({"index": 0, "vehicle": "uav1"})
    rec.state("executing", 3.0)
    rec.close()  # a crash: no summary
    before = {p.name: p.read_bytes() for p in rec.dir.iterdir() if p.suffix == ".jsonl"}
    again = MissionRecorder.reopen(rec.dir)
    assert again.run == 2 and len(again.captures) == 1  # the manifest so far is kept
    again.event({"kind": "recovered", "message": "run 2"})
    again.telemetry({"vehicle_id": "uav1", "t_s": 0.0})
    again.state("recovering", 0.0)
    again.flush()
    for name, old in before.items():
        new = (rec.dir / name).read_bytes()
        assert new.startswith(old) and len(new) > len(old), name
        runs = [json.loads(line)["run"] for line in new.decode().splitlines()]
        assert runs == [1, 2], (name, runs)
    assert find_unfinished(tmp_path)[0]["run"] == 2
    again.finish({"outcome": "landed"})
    assert find_unfinished(tmp_path) == []
    with pytest.raises(FleetError, match="finished"):
        MissionRecorder.reopen(rec.dir)


def _in_air(sim: SimFleet) -> dict[str, bool]:
    """Which simulated autopilots (the vehicles and the second ones) are armed or in the air."""
    return {f"{v.id}{' (second)' if v in sim.twins else ''}":
            v.true_state().armed or v.true_state().in_air for v in [*sim.vehicles, *sim.twins]}


@pytest.mark.timeout(180)
def test_a_recovered_vehicle_with_a_second_autopilot_lands_with_it_the_others_wait() -> None:
    """The interrupted mission flew uav1 and uav2 while a second autopilot with uav2's system
    id (the ``duplicate`` fault, 25 m east) heard uav2's commands and flew too: the recovery
    hears both on uav2's link (positions jumping 25 m in the air), lands uav2 at once (both
    land) and takes it out of mission control; uav1 waits in the air for the operator as
    every recovered vehicle does, then lands. Fails with the recovery's guard off: no event,
    uav2 and its twin keep hovering."""
    plan = synthetic_plan(2)
    base = free_udp_base(2)
    tol = tolerances(health_timeout_s=30.0)
    with sim_for(plan, base, params=QUICK_SIM, faults=[parse_fault("uav2:duplicate:0")]) as sim:
        first = FleetMission(plan, fleet_for(2, base), tol, safety())

        async def interrupted_flight() -> None:
            try:
                await first.connect()  # no preflight: it would refuse (the guard)
                for v in first.vehicles.values():
                    await v.arm()
                    await v.takeoff()
                assert await asyncio.to_thread(
                    sim.wait_until, lambda: all(_in_air(sim).values())
                    and all(v.true_state().in_air for v in sim.vehicles), 60.0), _in_air(sim)
            finally:
                await first.close()  # a crash: nobody lands them

        asyncio.run(interrupted_flight())
        assert len(sim.twins) == 1
        m = RecoveryMission(plan, fleet_for(2, base), tol, safety())

        async def recover() -> Any:
            try:
                await m.connect()
                await m.preflight()
                dup = [e for e in m.events if e.kind == "duplicate_autopilot"]
                assert [e.vehicle_id for e in dup] == ["uav2"], [e.kind for e in m.events]
                assert "two autopilots answer with system id 2" in dup[0].message
                assert dup[0].data["landing"] and dup[0].data["evidence"]["system_id"] == 2
                assert "uav2" in m.recovered and "jumped" in m.recovered["uav2"][
                    "duplicate_autopilot"]
                assert not m.runs["uav2"].controllable and m.runs["uav1"].controllable
                run = asyncio.create_task(m.run())
                # both autopilots of uav2 land and disarm; uav1 is left in the air, waiting
                assert await asyncio.to_thread(
                    sim.wait_until, lambda: not _in_air(sim)["uav2"]
                    and not _in_air(sim)["uav2 (second)"], 60.0), _in_air(sim)
                assert sim.vehicle("uav1").true_state().in_air and not run.done()
                await m.land()
                return await asyncio.wait_for(run, 90.0)
            finally:
                await m.close()

        res = asyncio.run(recover())
        assert not any(_in_air(sim).values()), _in_air(sim)
    assert res.phase == "landed", res
