"""What real PX4 (measured on PX4 SIH v1.16) requires of the ground side, beyond MAVSDK's API.

- After an offboard flight and landing PX4 stays in OFFBOARD while disarmed, reports not
  armable (no setpoints) and refuses to arm until its mode changes: ``leave_offboard_on_ground``
  commands Hold (preflight and takeoff call it).
- PX4 announces the takeoff altitude it uses ("Using default takeoff altitude: 5.0 m"; the
  simulated fleet says "Using takeoff altitude: ..."): ``announced_takeoff_alt_m`` reads it, so
  a takeoff can be verified from PX4's own words (its navigator may still use an older
  ``MIS_TAKEOFF_ALT``, see ``Vehicle.wait_params_applied``).
"""

from __future__ import annotations

import logging
import re

from fleet.errors import CommandFailed
from fleet.link.protocol import VehicleLink

log = logging.getLogger(__name__)
# modes an RC pilot flies in: a vehicle switched into one of them is left to the pilot
MANUAL_MODES = frozenset({"MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED", "RATTITUDE"})
# modes in which a vehicle only holds in the air (its own or PX4's holding, or OFFBOARD with
# nobody streaming): nobody flies it home or down
HOLDING_MODES = frozenset({"HOLD", "TAKEOFF", "OFFBOARD", "READY"})
TAKEOFF_ALT_TEXT = re.compile(r"takeoff altitude: (-?[0-9]+(?:\.[0-9]+)?) m")


async def leave_offboard_on_ground(v: VehicleLink) -> bool:
    """Command Hold when ``v`` is disarmed on the ground in OFFBOARD and wait until the mode
    left OFFBOARD. Returns True when it had to (a no-op in the air or in any other mode)."""
    if v.armed or v.in_air or v.flight_mode != "OFFBOARD":
        return False
    await v.hold()
    limit_s = v.tol.offboard_confirm_timeout_s
    if not await v.wait_until(lambda: v.flight_mode != "OFFBOARD", limit_s):
        raise CommandFailed(f"still in OFFBOARD on the ground {limit_s:.0f} s after Hold", v.id)
    log.info("%s: was in OFFBOARD on the ground (after an offboard landing): now %s", v.id,
             v.flight_mode)
    return True


def announced_takeoff_alt_m(v: VehicleLink, since_s: float) -> float | None:
    """The takeoff altitude the autopilot announced at or after ``since_s`` (``v``'s clock),
    or None when it said nothing (yet)."""
    for txt in v.status_texts_since(since_s):
        match = TAKEOFF_ALT_TEXT.search(txt)
        if match:
            return float(match.group(1))
    return None
