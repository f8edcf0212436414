"""Taking vehicles back under mission control.

Two cases, both on a ``fleet.mission.fleet_mission.FleetMission``:

- ``RecoveryMission``: a ground station restarted after a crash attaches to the vehicles of an
  interrupted mission that may still be in the air. ``connect()`` connects every vehicle and
  reads its GPS origin, without health wait, preflight, arming or camera set-up; a vehicle that
  does not answer within ``connect_timeout_s`` is left out (``unreachable``: reported, never
  counted as landed) so the others can be brought down (while none answers, it keeps trying).
  ``preflight()`` only reads and reports each vehicle's state (event ``recovered``), after the
  single-autopilot guard (fleet.mission.recovery_guard: the links record from their connection
  over the preflight's window; a vehicle whose link hears two autopilots with its system id is
  landed at once, both of them, and leaves mission control: event ``duplicate_autopilot``). PX4 held
  the vehicles when the old setpoint stream stopped (offboard-loss failsafe, COM_OBL_RC_ACT = 5
  Hold, set by the first run's preflight); the recovered mission streams nothing until told.
  ``run()`` then waits in phase ``recovering`` for ``return_home()`` (planned separated return
  legs from where the vehicles are, fleet.mission.phases._fly_return, then land), ``abort()``
  (Hold, return, ends ``aborted``) or ``land()`` (land in place). Vehicles on the ground stay
  there; a vehicle in a manual mode with no failsafe active is an RC pilot's and is left to the
  pilot. When every vehicle is down already, it ends at once.
- ``rejoin_vehicles`` (in ``fleet.mission.rejoin``, names re-exported here): an operator's
``resume`` of
  a paused mission may take back a vehicle that an autopilot failsafe (not an RC pilot) put in
  Hold.
"""

from __future__ import annotations

import asyncio
import logging
from typing import Any

from fleet.errors import FleetError
from fleet.link.protocol import VehicleLink
from fleet.link.px4_rules import MANUAL_MODES
from fleet.mission.core import MissionCore
from fleet.mission.fleet_mission import FleetMission
from fleet.mission.operator_requests import _Interrupted
from fleet.mission.phases import _fly_return, _wait_until
from fleet.mission.recovery_guard import check_recovered, start_watch
from fleet.mission.sequence import _land_all, _safe_end
from fleet.mission.state import FleetPhase
from fleet.stream.setpoints import SetpointGenerator

log = logging.getLogger(__name__)
__all__ = ["RecoveryMission", "vehicle_report"]


def vehicle_report(v: VehicleLink) -> dict[str, Any]:
    """What a recovering ground station knows of one vehicle (JSON-ready)."""
    pv = v.pos_vel_enu()
    if not v.link_ok:
        word = "not connected"
    elif v.in_air:
        word = "in_air"
    elif v.armed:
        word = "armed_on_ground"
    else:
        word = "on_ground"
    return {"state": word, "connected": v.link_ok, "armed": v.armed, "in_air": v.in_air,
            "flight_mode": v.flight_mode, "failsafe": v.failsafe_active,
            "pos_enu": [round(float(x), 2) for x in pv[0]] if pv else None,
            "battery_pct": v.battery_pct}


class RecoveryMission(FleetMission):
    """A FleetMission attached to an interrupted mission's vehicles (see the module docstring)."""

    recovered: dict[str, dict[str, Any]]
    unreachable: set[str]

    async def connect(self) -> None:
        self.unreachable = set()
        await _attach_fleet(self)

    async def preflight(self) -> None:
        """No preflight and no arming: the vehicles may be flying. The single-autopilot guard
        (landing a vehicle with a twin), then reads and reports each one."""
        twins = await check_recovered(self, self.unreachable)
        self.recovered = {vid: vehicle_report(v) for vid, v in self.vehicles.items()}
        for vid, ev in twins.items():
            self.recovered[vid]["duplicate_autopilot"] = ev.describe()
        for vid, v in self.vehicles.items():
            if v.flight_mode in MANUAL_MODES and not v.failsafe_active:
                self.runs[vid].controllable = False  # an RC pilot flies it
        airborne = [vid for vid, r in self.recovered.items() if r["in_air"]]
        if any(r["in_air"] or r["armed"] for r in self.recovered.values()):
            # it has taken over vehicles that are flying (or armed): from here on every failure
            # ends in safe_end (land), as after the first arm of a mission of its own
            self.armed_once = True
        self.emit("recovered", f"attached to {len(self.vehicles)} vehicles, "
                  f"{len(airborne)} in the air ({', '.join(airborne) or 'none'}); "
                  + (f"{', '.join(sorted(twins))} landing (two autopilots); " if twins else "")
                  + "waiting for return or land", level=logging.WARNING,
                  vehicles=self.recovered)

    async def _sequence(self) -> None:
        await _recovery_sequence(self)


async def _attach_one(m: MissionCore, v: VehicleLink) -> None:
    try:
        await v.connect()
        start_watch(v, m.tol.single_autopilot_guard)  # fleet.mission.recovery_guard
        await v.read_origin(m.plan.origin)

        def seen() -> bool:
            return v.latest("in_air") is not None and v.latest("armed") is not None \
                and v.pos_vel_enu() is not None and v.latest("flight_mode") is not None

        await _wait_until(m, seen, m.tol.health_timeout_s, "first telemetry", interruptible=False)
    except BaseException:
        await v.close()
        raise
    v.add_listener(m.on_telemetry_change)
    assert v.frame is not None
    m.runs[v.id].generator = SetpointGenerator(v.id, m.vplans[v.id].trajectory, v.frame)


async def _attach_fleet(m: MissionCore) -> None:
    """Connect every vehicle of ``m`` without touching it. Vehicles that do not answer within
    ``connect_timeout_s`` are left out (``unreachable``, reported; their autopilot's failsafe has
    them) so the others can be brought down; while none answers at all, it keeps trying."""
    m.bind_loop()
    m.set_phase(FleetPhase.RECOVERING)
    unreachable: set[str] = getattr(m, "unreachable", set())
    while True:
        res = await asyncio.gather(*(_attach_one(m, m.vehicles[vid]) for vid in m.ids),
                                   return_exceptions=True)
        failed = []
        for vid, r in zip(m.ids, res, strict=True):
            if isinstance(r, FleetError):
                m.emit("connection_failed", str(r), vid, logging.WARNING)
                failed.append(vid)
            elif isinstance(r, BaseException):
                raise r
        if len(failed) < len(m.ids):
            break
    unreachable.update(failed)
    if failed:
        m.emit("not_connected", f"{', '.join(failed)} did not answer: left to its own failsafe, "
               "reported as not landed", level=logging.ERROR, vehicles=failed)
    m.emit("connected", f"reconnected {len(m.ids) - len(failed)} of {len(m.ids)} vehicles",
           origins={v.id: v.origin.model_dump() if v.origin else None
                    for v in m.vehicles.values()})


async def _recovery_sequence(m: MissionCore) -> None:
    """Wait for return / abort / land (or every vehicle down by itself), then do it."""
    final = "landed"
    try:
        while m.requests.pending is None:
            if not any(v.in_air or v.armed for v in m.vehicles.values()):
                m.emit("recovery_down", "every vehicle is on the ground and disarmed")
                break
            await m.requests.wait(0.1)
        req = m.requests.take()
        if req in ("abort", "return"):
            final = "aborted" if req == "abort" else "landed"
            try:
                await _fly_return(m)
            except _Interrupted as again:
                if again.request != "land":
                    raise FleetError(f"unexpected request {again.request}") from None
        await _land_all(m, final)
    except Exception as err:  # e.g. the return's OFFBOARD refused: land what is in the air
        if not m.armed_once or m.safe_end_done:
            raise
        await _safe_end(m, err)
        raise
    finally:
        m.deadman.disarm()
