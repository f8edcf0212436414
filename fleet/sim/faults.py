"""Scheduled fault injection: ``VEHICLE:KIND:AT_S[:ARG]`` specs, as the command line takes them.

Kinds (AT_S = seconds of simulated time since the fleet started):
- ``link_drop:AT:DURATION``      stop sending and receiving for DURATION s;
- ``gps_loss:AT[:DURATION]``     fix lost (no DURATION, or 0: for good);
- ``low_battery:AT:PCT``         remaining charge set to PCT %;
- ``slow:AT:FACTOR``             velocity limits capped at FACTOR (0 < FACTOR <= 1);
- ``drift:AT:VN,VE,VD``          unseen velocity bias in m/s (NED);
- ``operator_mode:AT:MODE``      an RC operator switches to MODE (hold, posctl, land, rtl, ...);
- ``duplicate:AT[:EAST_M,NORTH_M]`` a second autopilot with the vehicle's system id boots and
  sends to the vehicle's ground port from a home EAST_M, NORTH_M metres away (default
  ``DUPLICATE_OFFSET_M``): a duplicated MAV_SYS_ID. Its clock starts at AT (AT = 0: booted with
  the fleet, the two boot clocks alike); it answers commands as any autopilot does. Only the
  UDP fleet (``fleet.sim.fleet.SimFleet``) has it: there is no second sender in process.
VEHICLE is a vehicle id (``uav2``) or a system id (``2``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from fleet.errors import FleetError
from fleet.sim.px4 import Px4Mode

if TYPE_CHECKING:
    from fleet.sim.vehicle_core import VehicleCore

FAULT_KINDS = ("link_drop", "gps_loss", "low_battery", "slow", "drift", "operator_mode",
               "duplicate")
#: the kinds a fleet applies itself (a new sender), not ``FaultSpec.apply`` on one vehicle
FLEET_KINDS = frozenset({"duplicate"})
DUPLICATE_OFFSET_M = (25.0, 0.0)  # east, north: another place than any launch point's


class FaultSpecError(FleetError):
    """A malformed fault spec."""

    def __init__(self, spec: str, reason: str) -> None:
        super().__init__(f"bad fault spec {spec!r}: {reason}")
        self.spec = spec


@dataclass(frozen=True)
class FaultSpec:
    vehicle: str
    kind: str
    at_s: float
    arg: str = ""

    def matches(self, vehicle_id: str, system_id: int) -> bool:
        return self.vehicle in (vehicle_id, str(system_id))

    def offset_en_m(self) -> tuple[float, float]:
        """A ``duplicate``'s home offset (east, north) in metres from the vehicle's."""
        if not self.arg:
            return DUPLICATE_OFFSET_M
        east, north = (float(x) for x in self.arg.split(","))
        return east, north

    def apply(self, vehicle: VehicleCore) -> None:
        if self.kind in FLEET_KINDS:
            raise FleetError(f"fault {self.kind} is the fleet's to apply (a second sender), "
                             "not a vehicle's")
        a = self.arg
        if self.kind == "link_drop":
            vehicle.link_drop(float(a))
        elif self.kind == "gps_loss":
            d = float(a) if a else 0.0
            vehicle.gps_loss(True, d if d > 0 else None)
        elif self.kind == "low_battery":
            vehicle.low_battery(float(a))
        elif self.kind == "slow":
            vehicle.slow(float(a))
        elif self.kind == "drift":
            vehicle.drift(tuple(float(x) for x in a.split(",")))  # type: ignore[arg-type]
        elif self.kind == "operator_mode":
            vehicle.operator_mode(a)


def parse_fault(spec: str) -> FaultSpec:
    """Parse ``VEHICLE:KIND:AT_S[:ARG]``; raises FaultSpecError naming what is wrong."""
    parts = spec.strip().split(":")
    if len(parts) < 3 or len(parts) > 4:
        raise FaultSpecError(spec, "expected VEHICLE:KIND:AT_S[:ARG]")
    vehicle, kind, at = parts[0], parts[1].lower(), parts[2]
    arg = parts[3] if len(parts) == 4 else ""
    if not vehicle:
        raise FaultSpecError(spec, "missing vehicle")
    if kind not in FAULT_KINDS:
        raise FaultSpecError(spec, f"unknown kind {kind!r}; expected one of {FAULT_KINDS}")
    try:
        at_s = float(at)
    except ValueError:
        raise FaultSpecError(spec, f"AT_S {at!r} is not a number") from None
    if at_s < 0:
        raise FaultSpecError(spec, "AT_S must be >= 0")
    try:
        _check_arg(kind, arg)
    except ValueError as err:
        raise FaultSpecError(spec, str(err)) from None
    return FaultSpec(vehicle, kind, at_s, arg)


def _check_arg(kind: str, arg: str) -> None:
    if kind == "link_drop":
        if not arg or float(arg) <= 0:
            raise ValueError("link_drop needs a DURATION > 0 s")
    elif kind == "gps_loss":
        if arg and float(arg) < 0:
            raise ValueError("gps_loss DURATION must be >= 0")
    elif kind == "low_battery":
        if not arg or not 0 <= float(arg) <= 100:
            raise ValueError("low_battery needs PCT in 0..100")
    elif kind == "slow":
        if not arg or not 0 < float(arg) <= 1:
            raise ValueError("slow needs FACTOR in (0, 1]")
    elif kind == "drift":
        vals = arg.split(",")
        if len(vals) != 3:
            raise ValueError("drift needs VN,VE,VD in m/s")
        [float(v) for v in vals]
    elif kind == "operator_mode":
        Px4Mode.parse(arg)
    elif kind == "duplicate" and arg:
        vals = arg.split(",")
        if len(vals) != 2:
            raise ValueError("duplicate takes EAST_M,NORTH_M in metres")
        [float(v) for v in vals]
