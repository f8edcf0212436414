"""A land asked while a vehicle's link is down (fleet.mission.sequence.land_all), in virtual time
(tests/vt_helpers.py): that vehicle cannot be told then, but once its link is back, still in the
air in a mode of ours (its autopilot's offboard-loss Hold), it is told to land like the others.
It was skipped for good: left hovering until ``land_timeout_s``, the mission "failed" with the
vehicle still in the air."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import synthetic_plan
from vt_helpers import VtFlight

LINK_DOWN_S = 4.0


def test_a_vehicle_whose_link_comes_back_during_the_landing_is_landed_too() -> None:
    f = VtFlight(synthetic_plan(2, n_captures=1))
    m = f.m

    async def scenario(f: VtFlight, task: object) -> None:
        await f.executing(2.0)
        f.vehicle("uav1").link_drop(LINK_DOWN_S)
        await f.event("link_lost", "uav1")
        await m.land()  # uav1 cannot hear it now
        assert "land_skipped" in f.kinds()
        await f.event("link_regained", "uav1")

    res = f.fly(scenario)
    assert all(f.on_ground().values()), f.on_ground()
    assert res.phase == "landed" and res.vehicle_state == dict.fromkeys(m.ids, "landed"), \
        (res.phase, res.vehicle_state)
    assert "land_timeout" not in f.kinds()
    assert any(e.kind == "land_again" and e.vehicle_id == "uav1" for e in m.events)
