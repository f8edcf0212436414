"""An operator's resume takes back a vehicle that a failsafe (not an RC pilot) put in Hold.

Against the simulated fleet over real MAVSDK UDP on 127.0.0.1: a 4 s link drop of uav2 stops its
setpoints, the autopilot's offboard-loss failsafe holds it (COM_OBL_RC_ACT 5, as on PX4) and the
fleet pauses. ``resume()`` runs a fresh in-air preflight of uav2, re-enters OFFBOARD, flies it
back to its planned position at the paused mission time and resumes the clock. An RC pilot's
switch to the very same mode (Hold) afterwards stays final: resume is refused.
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from daemon.processes import free_udp_base
from fleet.errors import CommandFailed
from fleet.flight import FleetMission
from fleet.sim.px4 import Px4Mode

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import fleet_for, safety, sim_for, synthetic_plan, tolerances, wait_for


def _has(m: FleetMission, kind: str, vid: str | None = None) -> bool:
    return any(e.kind == kind and (vid is None or e.vehicle_id == vid) for e in m.events)


@pytest.mark.slow
@pytest.mark.timeout(180)
def test_resume_takes_back_a_failsafe_held_vehicle_but_not_a_piloted_one() -> None:
    plan = synthetic_plan(2, side_m=14.0)
    base = free_udp_base(2)
    with sim_for(plan, base) as sim:
        m = FleetMission(plan, fleet_for(2, base), tolerances(), safety())

        async def main() -> Any:
            await m.connect()
            await m.preflight()
            task = asyncio.create_task(m.run())
            assert await wait_for(lambda: m.phase == "executing" or task.done(), 60.0)
            assert await wait_for(lambda: m.mission_time_s > 2.0, 10.0)
            sim.vehicle("uav2").link_drop(4.0)
            assert await wait_for(lambda: _has(m, "link_lost", "uav2"), 5.0)
            assert m.phase == "paused"
            # the autopilot's failsafe holds it; after the link is back it is not under control
            assert await wait_for(lambda: _has(m, "failsafe_hold", "uav2"), 10.0), \
                [e.kind for e in m.events]
            assert sim.vehicle("uav2").true_state().mode is Px4Mode.LOITER
            assert not m.ctl_ok["uav2"] and "uav2" in m.failsafe_held
            assert await wait_for(lambda: m.clock.stopped and not m.monitor.active, 10.0), \
                m.monitor.active
            tau_paused = m.mission_time_s

            m.resume()  # before the fix: "cannot resume: uav2 not under mission control"
            assert await wait_for(lambda: _has(m, "rejoined") or _has(m, "resume_failed"),
                                  40.0)
            assert _has(m, "rejoin_preflight_ok") and _has(m, "rejoin"), \
                [e.message for e in m.events if e.kind == "resume_failed"]
            assert _has(m, "rejoined")
            assert m.ctl_ok["uav2"] and m.stream["uav2"] == "plan"
            assert sim.vehicle("uav2").true_state().mode is Px4Mode.OFFBOARD
            # the rejoin leg ended at its planned position at the paused mission time
            pv = m.vehicles["uav2"].pos_vel_enu()
            assert pv is not None
            planned = m.vplans["uav2"].trajectory.position(tau_paused)
            assert float(np.linalg.norm(pv[0] - planned)) < m.tol.hover_tolerance_m * 2
            assert await wait_for(lambda: m.phase == "executing" and
                                  m.mission_time_s > tau_paused + 1.0, 10.0)

            # an RC pilot switches uav1 to Hold: the same mode, but no failsafe -> final
            sim.vehicle("uav1").operator_mode("HOLD")
            assert await wait_for(lambda: _has(m, "left_offboard", "uav1"), 5.0)
            assert "uav1" not in m.failsafe_held and not _has(m, "failsafe_hold", "uav1")
            assert await wait_for(lambda: m.phase == "paused", 5.0)
            with pytest.raises(CommandFailed, match="uav1 not under mission control"):
                m.resume()
            await m.land()
            res = await asyncio.wait_for(task, 90.0)
            await m.close()
            return res

        res = asyncio.run(main())
    assert res.phase == "landed" and all(res.landed.values()), res
    for vid in ("uav1", "uav2"):
        st = sim.vehicle(vid).true_state()
        assert not st.in_air and not st.armed, (vid, st)
