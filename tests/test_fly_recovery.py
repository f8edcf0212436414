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
from fleet.mission import RecoveryMission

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
