"""The end of the daemon's stop sequence: no vehicle known in the air is given up silently.

``keep_landing(ctx, out, retry_s, now)`` runs once the flight task has ended (by itself, or
cancelled by the stop sequence after ``flight.land_timeout_s`` + ``LAND_GRACE_S``,
daemon.service.shutdown): the mission's vehicle connections are still open. As long as a
vehicle is in the air with its link up, it is commanded to land again (``MissionHandle.
land_vehicle``), each vehicle on its own, at most once every ``retry_s``
(``flight.land_retry_s``); the first re-send to a vehicle is logged at WARNING, the next ones
at DEBUG. Each time the set of vehicles not down (or why) changes, a ``not_down`` event
(WARNING) names them with why (``in the air (mode HOLD)``, ``no link``, ``an RC pilot flies
it``) and the status's ``last_error`` says the same (what it said before comes back once every
vehicle is down).

A vehicle in the air WITHOUT a link cannot be told anything: it is left to PX4's own failsafe
(the offboard-loss action ``COM_OBL_RC_ACT`` = 5 Hold and the data-link loss action
``NAV_DLL_ACT``, ``FlightTolerances.datalink_loss_action``, both set by the preflight,
fleet.safety.preflight: by default it holds where it is), named as such in the ``not_down``
event; a vehicle an RC pilot flies (a manual mode, not taken by a failsafe) is the pilot's and
is not commanded. A vehicle landed but still armed is waited for to disarm (``DISARM_WAIT_S``
at most). The wait ends when no vehicle is in the air with a link the daemon may command:
``keep_landing`` returns the vehicles then not confirmed down (disarmed on the ground; empty:
every vehicle is down).
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from typing import TYPE_CHECKING

from fleet.errors import FleetError
from fleet.link import MANUAL_MODES

if TYPE_CHECKING:
    from daemon.service.mission_context import MissionContext, MissionOutput
    from fleet.mission import VehicleSnapshot

log = logging.getLogger(__name__)
KEEP_LANDING_POLL_S = 0.5  # how often the vehicles' states are looked at again
NO_LINK = "no link: left to PX4's failsafe"
PILOTED = "an RC pilot flies it"
NOT_DOWN = "vehicles not down: "
ON_GROUND_ARMED = "armed on the ground"
#: how long a vehicle armed on the ground (landed, link up) is waited for to disarm (PX4's
#: COM_DISARM_LAND is 2 s by default)
DISARM_WAIT_S = 10.0


def not_down_reason(v: VehicleSnapshot) -> str | None:
    """Why ``v`` is not down (None: seen disarmed on the ground)."""
    if not v.in_air:
        if not v.armed:
            return None
        return ON_GROUND_ARMED if v.link_ok else f"{ON_GROUND_ARMED}, {NO_LINK}"
    if not v.link_ok:
        return f"in the air, {NO_LINK}"
    if not v.under_control and v.flight_mode in MANUAL_MODES:
        return f"in the air (mode {v.flight_mode}), {PILOTED}"
    return f"in the air (mode {v.flight_mode})"


def _commandable(reason: str) -> bool:
    return reason.startswith("in the air (mode") and PILOTED not in reason


async def keep_landing(ctx: MissionContext, out: MissionOutput, retry_s: float,
                       now: Callable[[], float]) -> dict[str, str]:
    """See the module docstring; returns ``{vehicle id: why not down}`` when it ends (empty:
    every vehicle of ``ctx.mission`` is down). ``now``: the daemon's clock (s)."""
    m = ctx.mission
    if m is None:
        return {}
    sent: dict[str, float] = {}
    warned: set[str] = set()
    grounded: dict[str, float] = {}  # since when a vehicle is armed on the ground
    told: dict[str, str] = {}  # what the last not_down event said (nothing yet)
    before = ctx.last_error  # put back once every vehicle is down
    while True:
        snap = m.fleet_snapshot()
        stuck = {vid: why for vid, v in snap.vehicles.items()
                 if (why := not_down_reason(v)) is not None}
        if stuck != told:
            told = stuck
            _report(ctx, out, stuck, before)
        t = now()
        todo = [vid for vid, why in stuck.items() if _commandable(why)]
        disarming = [vid for vid, why in stuck.items() if why == ON_GROUND_ARMED
                     and t - grounded.setdefault(vid, t) < DISARM_WAIT_S]
        if not todo and not disarming:
            return stuck
        for vid in todo:
            if t - sent.get(vid, -math.inf) < retry_s:
                continue
            sent[vid] = t
            logf = log.debug if vid in warned else log.warning  # a repeat at DEBUG
            warned.add(vid)
            logf("%s still %s after the land: land commanded again", vid, stuck[vid])
            try:
                await m.land_vehicle(vid)
            except FleetError as err:
                logf("land again on %s refused: %s", vid, err)
        await asyncio.sleep(KEEP_LANDING_POLL_S)


def _report(ctx: MissionContext, out: MissionOutput, stuck: dict[str, str],
            before: str | None) -> None:
    """The ``not_down`` event and ``last_error`` for ``stuck`` (``before``: the status's
    ``last_error`` before the first report, given back when nothing is stuck any more)."""
    if not stuck:
        if ctx.last_error is not None and ctx.last_error.startswith(NOT_DOWN):
            ctx.last_error = before
        out.event("not_down", "every vehicle is down", data={"vehicles": {}})
        return
    text = NOT_DOWN + "; ".join(f"{vid} {why}" for vid, why in sorted(stuck.items()))
    ctx.last_error = text
    out.event("not_down", text, level="warning", data={"vehicles": dict(stuck)})
    out.publish_status()
