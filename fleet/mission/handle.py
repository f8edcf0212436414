"""What the fleet exposes to its driver (the daemon, ``reconfleet fly``): the ``MissionHandle``
protocol a running mission satisfies, and ``FleetSnapshot``, a frozen picture of it.

``FleetMission`` and ``RecoveryMission`` (fleet.mission.fleet_mission, fleet.mission.recovery) are
MissionHandles.
``FleetMission.fleet_snapshot()`` builds a ``FleetSnapshot``; ``FleetMission.snapshot()`` is its
``as_dict()``, the JSON-ready form the daemon's payloads and the telemetry records read (keys
unchanged: ``mission_time_s``, ``duration_s``, ``clock_rate``, ``phase``, ``min_separation_m``,
``vehicles[id]`` with the ``VehicleSnapshot.WIRE_FIELDS``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

from fleet.mission.state import FleetPhase
from fleet.mission.types import FlightEvent, FlightResult

if TYPE_CHECKING:
    from fleet.mission.replanner import _Replanner


def _vec(x: tuple[float, float, float] | None) -> list[float] | None:
    return None if x is None else [round(float(v), 3) for v in x]


@dataclass(frozen=True)
class VehicleSnapshot:
    """One vehicle at one instant. Positions and velocities: plan ENU (m, m/s); None where
    telemetry has no value yet. ``stream``: what the setpoint loop sends it (None: nothing)."""

    vehicle_id: str
    pos_enu: tuple[float, float, float] | None
    vel_enu: tuple[float, float, float] | None
    lat_deg: float | None
    lon_deg: float | None
    alt_m: float | None  # AMSL
    yaw_rad: float | None
    battery_pct: float | None
    flight_mode: str
    armed: bool
    in_air: bool
    link_ok: bool
    tracking_error_m: float | None  # distance to the planned position now
    captures_done: int
    captures_planned: int
    stream: str | None
    position_age_s: float  # since the last position sample (inf: none yet)
    under_control: bool  # not taken by an RC pilot or an autopilot failsafe
    failsafe_active: bool | None = None  # the autopilot reports a failsafe (None: unknown)

    def recovery_report(self) -> dict[str, Any]:
        """What a recovering ground station knows of the vehicle (JSON-ready; the form of
        ``fleet.mission.recovery.vehicle_report``, None where that has NaN)."""
        if not self.link_ok:
            word = "not connected"
        elif self.in_air:
            word = "in_air"
        elif self.armed:
            word = "armed_on_ground"
        else:
            word = "on_ground"
        return {"state": word, "connected": self.link_ok, "armed": self.armed,
                "in_air": self.in_air, "flight_mode": self.flight_mode,
                "failsafe": self.failsafe_active,
                "pos_enu": [round(float(x), 2) for x in self.pos_enu] if self.pos_enu else None,
                "battery_pct": self.battery_pct}

    def as_dict(self) -> dict[str, Any]:
        """The wire form (``FleetMission.snapshot()["vehicles"][id]``)."""
        return {
            "pos_enu": _vec(self.pos_enu), "vel_enu": _vec(self.vel_enu),
            "lat": self.lat_deg, "lon": self.lon_deg, "alt": self.alt_m,
            "yaw_rad": self.yaw_rad, "battery_pct": self.battery_pct,
            "flight_mode": self.flight_mode, "armed": self.armed, "in_air": self.in_air,
            "link_ok": self.link_ok, "tracking_error_m": self.tracking_error_m,
            "captures_done": self.captures_done, "captures_planned": self.captures_planned,
            "stream": self.stream,
        }

    @property
    def on_ground(self) -> bool:
        """Disarmed and not in the air (what ``landed`` means in a ``FlightResult``)."""
        return not self.armed and not self.in_air


@dataclass(frozen=True)
class FleetSnapshot:
    """The mission at one instant: phase, mission time, per-vehicle state, separation, captures.

    ``mission_time_s``: plan time (s; clamped to ``duration_s`` outside EXECUTING / PAUSED);
    ``clock_rate``: d(mission time)/dt (0 paused, 1 running); ``min_separation_m``: the smallest
    vehicle-to-vehicle distance the monitor has seen (None: none yet); ``blocking``: the
    monitor's active conditions that a resume would be refused for; ``sortie``: the sortie
    flown or last flown, 1-based (None: a plan without sorties), recorded in state.json so that
    a restarted daemon can tell a return that ended in SWAP (daemon.service.swap_recovery)."""

    phase: FleetPhase
    mission_time_s: float
    duration_s: float
    clock_rate: float
    min_separation_m: float | None
    vehicles: Mapping[str, VehicleSnapshot]
    captures_taken: int
    captures_planned: int
    blocking: tuple[str, ...] = field(default=())
    dropout: Mapping[str, Any] | None = None  # fleet.mission.dropout._status while a vehicle left
    sortie: int | None = None
    #: vehicle -> what its link heard, for each vehicle whose link hears two autopilots
    #: (fleet.mission.flight_watch); empty: none
    duplicate_autopilot: Mapping[str, str] = field(default_factory=dict)


    def as_dict(self) -> dict[str, Any]:
        """The wire form returned by ``FleetMission.snapshot()`` (see the module docstring)."""
        return {"mission_time_s": self.mission_time_s, "duration_s": self.duration_s,
                "clock_rate": self.clock_rate, "phase": self.phase.value,
                "min_separation_m": self.min_separation_m,
                **({"dropout": dict(self.dropout)} if self.dropout is not None else {}),
                **({"sortie": self.sortie} if self.sortie is not None else {}),
                **({"duplicate_autopilot": dict(self.duplicate_autopilot)}
                   if self.duplicate_autopilot else {}),
                "vehicles": {vid: v.as_dict() for vid, v in self.vehicles.items()}}

    @property
    def all_on_ground(self) -> bool:
        return all(v.on_ground for v in self.vehicles.values())


def _finite_or_none(x: float) -> float | None:
    return x if math.isfinite(x) else None


@runtime_checkable
class MissionHandle(Protocol):
    """What a driver may call on a fleet mission. ``connect``, ``preflight``, then ``run``
    (returns the ``FlightResult`` once every vehicle is down); while it runs the commands below;
    ``close`` from ``finally``. Commands raise ``fleet.errors.CommandFailed`` when refused."""

    @property
    def phase(self) -> FleetPhase: ...

    @property
    def ids(self) -> list[str]: ...

    @property
    def duration_s(self) -> float: ...

    @property
    def armed_once(self) -> bool: ...

    @property
    def on_event(self) -> list[Callable[[FlightEvent], None]]: ...

    @property
    def events(self) -> list[FlightEvent]: ...

    # re-planning when a vehicle drops out (fleet.mission.replanner._Replanner; None: a drop
    # pauses the fleet): the driver sets it before ``run``
    replanner: _Replanner | None

    def position_ages_s(self) -> dict[str, float]:
        """Seconds since each vehicle's last position sample arrived (inf: none yet); cheap,
        for a driver polling faster than ``fleet_snapshot`` is worth building."""
        ...

    def drop(self, vehicle_id: str, reason: str = "operator") -> None: ...

    async def connect(self) -> None: ...

    async def preflight(self) -> None: ...

    async def run(self) -> FlightResult: ...

    def pause(self, reason: str = "operator") -> None: ...

    def resume(self) -> None: ...

    async def hold(self, reason: str = "operator") -> None: ...

    async def abort(self) -> None: ...

    async def return_home(self) -> None: ...

    async def land(self) -> None: ...

    async def land_vehicle(self, vehicle_id: str) -> None:
        """PX4 Land on one vehicle now (also after ``run`` ended, until ``close``)."""
        ...

    def fleet_snapshot(self) -> FleetSnapshot: ...

    def snapshot(self) -> dict[str, Any]: ...

    def result(self) -> FlightResult: ...

    async def close(self) -> None: ...
