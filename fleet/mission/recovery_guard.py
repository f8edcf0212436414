"""The single-autopilot guard of a recovery (fleet.mission.recovery.RecoveryMission): a ground
station restarted after a crash reconnects to vehicles that may be in the air and runs no
preflight, so the preflight's guard (fleet.safety.single_autopilot) would not look. Here it
does, over the same window: each vehicle's link records its raw reports from its connection
(``start_watch``, passive: nothing is sent), and before the recovery reports the vehicles
(``check_recovered``) the same rule is read. The rule holds in the air: its speed bound
(``single_autopilot_speed_mps``, 20 m/s) is above PX4's MPC_XY_VEL_MAX (12 m/s) and any speed
the plans fly.

The safe action when a vehicle's link hears two autopilots with its system id: Land on that
system id at once (both autopilots get the command, so both land where they are; PX4's Land
needs no setpoints and no position of ours), and the vehicle leaves mission control
(``controllable`` False: no return legs, no setpoints, which would steer both on a mix of their
telemetry). Rejected: Hold (both hover until their batteries say otherwise: not "on the
ground"), the planned return (its legs are computed from a position that is a mix of two
aircraft), RTL (two homes, one system: the return altitude and path are the autopilots', not
separated from the fleet's). The other vehicles recover as before. Event
``duplicate_autopilot`` (WARNING, the vehicle and the evidence; the Land is sent even when
the link reports the vehicle on the ground and disarmed, since those reports are a mix of both
autopilots'), and the vehicle's recovery
report (``RecoveryMission.recovered``) says it under ``duplicate_autopilot``.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Collection

from fleet.errors import AutopilotEvidence
from fleet.link.protocol import VehicleLink
from fleet.mission.core import MissionCore
from fleet.safety import single_autopilot
from fleet.safety.single_autopilot import duplicates_heard, stop_watches, wait_window

log = logging.getLogger(__name__)
__all__ = ["check_recovered", "start_watch"]


def start_watch(v: VehicleLink, on: bool) -> None:
    """Record ``v``'s reports from now on (its connection), when the guard is ``on``."""
    if on:
        single_autopilot.start_watch(v)


async def check_recovered(m: MissionCore,
                          unreachable: Collection[str]) -> dict[str, AutopilotEvidence]:
    """After the window: every connected vehicle whose link heard two autopilots is told to
    land and leaves mission control (module docstring); returns their evidence. The vehicles
    in ``unreachable`` (the recovery's, never connected) are not looked at. The recording
    stops either way (its ATTITUDE callbacks hold the GIL)."""
    tol = m.tol
    if not tol.single_autopilot_guard:
        log.warning("single-autopilot guard off (single_autopilot_guard): the recovery does not "
                    "look for a second autopilot with a vehicle's system id")
        return {}
    linked = {vid: v for vid, v in m.vehicles.items() if vid not in unreachable}
    try:
        await wait_window(linked, tol)
        found = duplicates_heard(linked, tol)
    finally:
        stop_watches(m.vehicles)
    for vid, ev in sorted(found.items()):
        await _land_twins(m, vid, ev)
    return found


async def _land_twins(m: MissionCore, vid: str, ev: AutopilotEvidence) -> None:
    v = m.vehicles[vid]
    m.flag_duplicate(vid, ev)  # not watched again
    # Land whatever the link says: its armed / in-air reports are a mix of the two autopilots,
    # so "on the ground" may be the parked twin's while the other one flies; a Land to an
    # autopilot already on the ground and disarmed leaves it there
    on_ground = not (v.in_air or v.armed)
    action = "landing it: a Land to this system id lands both"
    m.emit("duplicate_autopilot", f"{ev.describe()}: {action}; it leaves mission control",
           vid, logging.WARNING, evidence=dataclasses.asdict(ev), landing=True,
           reported_on_ground=on_ground)
    try:
        await v.land()
    except Exception as err:  # the landing of the rest (_land_all) asks again
        m.emit("land_failed", f"Land for the two autopilots refused: {err}", vid,
               logging.ERROR)
