"""The operator's commands to a running FleetMission (fleet.mission.fleet_mission): resume,
hold, abort, return home, land.

They run on the mission's event loop while ``run()`` runs. ``pause()`` / ``resume()`` ramp the
clock; ``hold`` pauses, then PX4 Hold once mission time stopped; ``abort`` is Hold now, then
the planned return and land; ``return_home`` and ``land`` are requests the running phase takes
up. The awaitable ones return once the mission has switched to the requested phase, not when
the vehicles have landed; ``run()`` returns then. ``drop`` is fleet.mission.dropout.
"""

from __future__ import annotations

import asyncio
import logging

from fleet.errors import CommandFailed, FleetError
from fleet.mission.core import MissionCore
from fleet.mission.phases import _reenter_offboard
from fleet.mission.rejoin import (
    _fly_rejoin_leg,
    _off_plan,
    _rejoin_candidates,
    _rejoin_legs,
    _rejoin_vehicles,
    _resume_blocking,
)
from fleet.mission.sorties import _request_next
from fleet.mission.state import _ENDED_PHASES, FleetPhase
from fleet.mission.vehicle_run import StreamMode

P = FleetPhase
_NO_HOLD = frozenset({P.LANDING, P.LANDED, P.ABORTED, P.FAILED, P.SWAP})
# the phases an abort / return / land request has been taken up in
_ASKED = frozenset({P.RETURNING, P.LANDING, P.LANDED, P.ABORTED, P.FAILED})
_ASK_WAIT_S = 10.0  # how long abort / return / land wait for the fleet to switch phase
#: why a hold (or a pause: no mission clock runs yet) is refused in phase TAKEOFF
TAKEOFF_REFUSAL = "cannot {what} during the take-off (the vehicles climb to their start points " \
    "and the mission clock has not started): land or abort"


def _resume(m: MissionCore) -> None:
    """``FleetMission.resume``: checks, then the resume task on the mission's TaskGroup."""
    if m.phase is P.SWAP:  # between sorties: fly the next one (fleet.mission.sorties)
        _request_next(m)
        return
    if m.phase not in (P.PAUSED, P.RETURNING):
        raise CommandFailed(f"cannot resume in phase {m.phase}")
    rejoin = _rejoin_candidates(m)
    blocking = _resume_blocking(m, rejoin)
    lost = [vid for vid in m.ids if vid not in m.dropped and (
            (not m.runs[vid].controllable and vid not in rejoin)
            or not m.vehicles[vid].link_ok)]
    if blocking or lost:
        why = blocking + [f"{v} not under mission control" for v in lost]
        raise CommandFailed("cannot resume: " + "; ".join(why))
    if not m.running:
        raise CommandFailed("cannot resume: the mission is not running")
    m.spawn(_resume_task(m, rejoin))


async def _resume_task(m: MissionCore, rejoin: list[str] | None = None) -> None:
    """Rejoin the vehicles in ``rejoin``, re-enter offboard for the ones we held (a leg back to
    the path first for one carried off it), then restart the clocks."""
    if rejoin and not await _rejoin_vehicles(m, rejoin):
        return  # stays paused; the event says why
    held = sorted(vid for vid, r in m.runs.items() if r.held_by_us)
    if held:
        try:
            await _reenter_offboard(m, held)
            if m.phase is P.PAUSED:  # a vehicle carried off its path: a leg back first
                far = _off_plan(m, held)
                if far:
                    await _fly_rejoin_leg(m, _rejoin_legs(m, far))
        except FleetError as err:  # the vehicles stay in Hold; the mission stays paused
            for r in m.runs.values():
                if r.stream == StreamMode.HOVER:
                    r.stop_stream()
            m.emit("resume_failed", f"cannot resume: {err}", err.vehicle_id, logging.ERROR)
            await m.hold_all("resume failed")
            return
    active = m.return_clock if m.phase is P.RETURNING else m.clock
    if active is not None:
        active.resume()
    for c in m.home_clocks():  # fleet.mission.battery_return
        c.resume()
    if m.phase is P.PAUSED:
        m.set_phase(P.EXECUTING)
    m.emit("resumed", "resuming")


async def _hold(m: MissionCore, reason: str) -> None:
    """``FleetMission.hold``: pause, and once mission time stopped, Hold on every vehicle."""
    if m.phase is P.TAKEOFF:
        raise CommandFailed(TAKEOFF_REFUSAL.format(what="hold"))
    if m.phase in _NO_HOLD:
        raise CommandFailed(f"cannot hold in phase {m.phase}")
    m.pause(reason)
    await asyncio.sleep(max(0.0, m.clock.ramp_end_s() - m.clock.now_s()))
    if m.phase in _NO_HOLD:
        return  # a land (or the end) came meanwhile: never hold a landing vehicle
    await m.hold_all(f"hold ({reason})")


async def _abort(m: MissionCore) -> None:
    """``FleetMission.abort``: Hold now, then the planned return legs, then land."""
    if m.phase in _ENDED_PHASES:
        raise CommandFailed(f"cannot abort in phase {m.phase}")
    if m.phase is not P.SWAP:  # in SWAP every vehicle is on the ground, disarmed
        await m.hold_all("abort")
    await _ask(m, "abort")


async def _ask(m: MissionCore, what: str) -> None:
    """Request ``what`` and wait (``_ASK_WAIT_S`` at most) until the fleet switched phase."""
    if m.phase in _ENDED_PHASES:
        raise CommandFailed(f"cannot {what} in phase {m.phase}")
    m.requests.post(what)
    await m.wait_phase(_ASKED, _ASK_WAIT_S)
