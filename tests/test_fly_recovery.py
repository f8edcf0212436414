"""fleet.recovery.RecoveryMission against the simulated fleet over real MAVSDK UDP: attaching to
vehicles that are all on the ground touches nothing (no arming, no preflight) and ends landed at
once; the per-vehicle report says where each one is."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import pytest

from daemon.processes import free_udp_base
from fleet.recovery import RecoveryMission

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, synthetic_plan, tolerances


@pytest.mark.timeout(60)
def test_recovery_of_a_fleet_on_the_ground_ends_at_once_without_arming() -> None:
    plan = synthetic_plan(2)
    base = free_udp_base(2)
    with sim_for(plan, base) as sim:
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
