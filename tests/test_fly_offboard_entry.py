"""Offboard entry when the setpoint loop did not stream (issue 10, return legs under load).

MAVSDK's ``offboard.start`` fails locally with NO_SETPOINT_SET when no ``set_*`` call came within
its ~3 s re-send window (px4-sih-mavlink-exchange.md section 2). Under heavy load the setpoint loop
may not tick during the stream-first second before the return legs' offboard start (an abort ended
FAILED that way). Here no setpoint loop runs at all: one simulated vehicle over real MAVSDK UDP
on the ground, its last setpoint is older than the re-send window, and ``enter_offboard`` must still
reach OFFBOARD (a setpoint sent synchronously right before the start).
"""

from __future__ import annotations

import asyncio
import sys
from pathlib import Path

from fleet.mission import FleetMission, airborne_checks, enter_offboard

sys.path.insert(0, str(Path(__file__).parent))
from fly_helpers import QUICK_SIM, fleet_for, safety, sim_for, synthetic_plan, tolerances
from sim_helpers import free_base_port, wait_for

RESEND_WINDOW_S = 3.1  # MAVSDK stops re-sending the last setpoint this long after it (recorded)
QUIET_S = 0.5  # no setpoint for this long (vehicle time; MAVSDK re-sends at 20 Hz): it stopped


def test_offboard_entry_without_a_streaming_loop_sends_a_setpoint_first() -> None:
    plan = synthetic_plan(1, base_alt_m=2.0, n_captures=1)
    base = free_base_port(1)
    with sim_for(plan, base, params=QUICK_SIM) as sim:
        m = FleetMission(plan, fleet_for(1, base), tolerances(), safety())
        sv = sim.vehicle("uav1")  # the simulated vehicle

        def resend_stopped() -> bool:
            with sv.lock:
                return sv.t - float(sv.ap._sp_last_t) > QUIET_S

        async def main() -> str:
            await m.connect()
            await m.preflight()
            try:
                pv = m.vehicles["uav1"].pos_vel_enu()
                assert pv is not None
                m.hover_enu["uav1"] = pv[0]  # on the ground: the start is refused by nothing
                gen = m.generators["uav1"]  # an old setpoint: MAVSDK's re-send then stops
                m.vehicles["uav1"].send_setpoint(gen.hold_at(pv[0], 0.0))
                await wait_for(sim, resend_stopped, 2.0 * RESEND_WINDOW_S,
                               "MAVSDK's re-sends of the old setpoint to stop")
                await enter_offboard(m)  # nothing streams: the loop is not running
                return m.vehicles["uav1"].flight_mode
            finally:
                await m.close()

        mode = asyncio.run(main())
        assert mode == "OFFBOARD", mode


class _SilentVehicle:
    """What ``airborne_checks`` reads first of a vehicle whose link is gone."""

    link_ok = False
    link_age_s = 3.2


def test_rejoin_check_names_the_link_age_not_a_heartbeat() -> None:
    tol = tolerances(link_timeout_s=1.5, heartbeat_timeout_s=0.7)
    reasons = asyncio.run(airborne_checks(_SilentVehicle(), tol))  # type: ignore[arg-type]
    assert reasons == ["not connected (no MAVLink message for 3.2 s, link timeout 1.5 s)"], \
        reasons
