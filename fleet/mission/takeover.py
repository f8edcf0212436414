"""A vehicle that left offboard in the air and that nothing brings back: land it, end the mission.

The monitor reports a vehicle that leaves OFFBOARD (``left_offboard``): the fleet pauses and never
forces it back (an RC pilot or an autopilot failsafe has it; fleet.mission.watch). An operator
may land it, abort, or (after an autopilot failsafe) rejoin it. Without one (``reconfleet fly``
has no resume; a daemon whose operator is away) the fleet would hover paused, and that vehicle
hold in the air, until a battery failsafe: so ``takeover_land_after_s`` after it left, a
vehicle still in the air in a holding mode (``HOLDING_MODES``: Hold, takeoff, OFFBOARD nobody
streams, ready), still not under mission control and with its link, is commanded to Land
(``takeover_timeout`` event), and the mission ends: while flying the plan (or paused) an
``abort`` is asked, so the others fly the planned return and every vehicle lands; during the
return legs, the return clock the ``left_offboard`` pause stopped is resumed. A vehicle in a
pilot's manual mode or one its autopilot already brings down (LAND, RTL) is left alone; one that
rejoined (``controllable`` again), left the mission (fleet.mission.dropout) or landed clears the
timer. The deadline is announced in the ``left_offboard`` event (``land_after_s``).
"""

from __future__ import annotations

import logging

from fleet.errors import FleetError
from fleet.link.px4_rules import HOLDING_MODES
from fleet.mission.core import MissionCore
from fleet.mission.state import FleetPhase

log = logging.getLogger(__name__)
_FLYING_PLAN = frozenset({FleetPhase.EXECUTING, FleetPhase.PAUSED})
_WATCHED = _FLYING_PLAN | {FleetPhase.RETURNING}


def started(m: MissionCore, vid: str) -> None:
    """``vid`` just left offboard in the air: its timer starts (the monitor's event)."""
    m.runs[vid].left_offboard_s = m.clock.now_s()


def check(m: MissionCore) -> None:
    """One monitor round: land the vehicles whose time is up and end the mission (see the
    module docstring)."""
    limit_s = m.tol.takeover_land_after_s
    now = m.clock.now_s()
    due: list[str] = []
    for vid, run in m.runs.items():
        t0 = run.left_offboard_s
        if t0 is None:
            continue
        v = m.vehicles[vid]
        if run.controllable or vid in m.dropped or not v.in_air:
            run.left_offboard_s = None  # back under control, left the mission, or down
            continue
        if limit_s is None or now - t0 < limit_s or m.phase not in _WATCHED \
                or not v.link_ok or v.flight_mode not in HOLDING_MODES:
            continue
        run.left_offboard_s = None
        due.append(vid)
    for vid in due:
        m.emit("takeover_timeout", f"{vid} left offboard {limit_s:.0f} s ago and still holds "
               f"in the air in {m.vehicles[vid].flight_mode} with no operator action: landing "
               "it; the mission ends (the others return and land)", vid, logging.WARNING,
               land_after_s=limit_s)
        m.spawn(_land(m, vid))
    if not due:
        return
    if m.phase in _FLYING_PLAN:
        m.requests.post("abort")
    elif m.return_clock is not None and m.return_clock.paused:
        m.return_clock.resume()  # the others go on with their return legs
        m.emit("return_resumed", "return legs resumed: the vehicle out of mission control "
               "is landing", vehicles=due)


async def _land(m: MissionCore, vid: str) -> None:
    try:
        await m.vehicles[vid].land()
    except FleetError as err:  # the landing of the others goes on
        m.emit("land_failed", str(err), vid, logging.ERROR)
