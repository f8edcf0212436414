"""The ground side asks the autopilot for fewer GLOBAL_POSITION_INT messages at connect
(``FlightTolerances.global_position_rate_hz``: each one is two Python callbacks holding the GIL
the setpoint thread needs); LOCAL_POSITION_NED, which the monitor and the tracking read, keeps
the autopilot's rate. Against the simulated fleet over real MAVSDK / UDP."""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

import pytest

from fleet.mission import FleetMission

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from sim_helpers import free_base_port


@pytest.mark.parametrize("rate_hz", [10.0, None])
def test_connect_sets_the_global_position_rate_only(rate_hz: float | None) -> None:
    plan = synthetic_plan(1, base_alt_m=2.0, n_captures=1)
    base = free_base_port(1)
    with sim_for(plan, base, params=QUICK_SIM) as sim:  # the quick profile's 1 s boot
        tel = sim.vehicle("uav1").telemetry
        default_s = tel.interval_s("GLOBAL_POSITION_INT")
        local_s = tel.interval_s("LOCAL_POSITION_NED")
        m = FleetMission(plan, fleet_for(1, base), tolerances(global_position_rate_hz=rate_hz),
                         safety())

        async def main() -> None:
            await m.connect()
            await m.close()

        asyncio.run(main())
        want = default_s if rate_hz is None else 1.0 / rate_hz
        assert tel.interval_s("GLOBAL_POSITION_INT") == pytest.approx(want)
        assert tel.interval_s("LOCAL_POSITION_NED") == local_s
    assert default_s == pytest.approx(0.02)  # the simulator streams it at PX4's 50 Hz
