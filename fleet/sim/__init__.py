"""Simulated PX4-compatible multicopters: over MAVLink 2 on UDP 127.0.0.1 (``SimFleet``,
``sim_specs_for``, ``SimVehicleSpec``) or in the ground process without UDP or MAVSDK
(``InProcessFleet`` stepped from a ``TimeSource``, ``links_for`` giving a mission its
``VehicleLink`` s to it: the virtual-time tests); faults (``FaultSpec``, ``parse_fault``); the
simulated autopilot's parts the tests drive directly (``Autopilot``, ``Battery``,
``ParamStore``, ``Setpoint``, ``Px4Mode``, the offboard and parameter wire helpers).
Timing and battery profiles (``SimParams.timing_profile`` "px4_sih" | "fast" | "quick",
``SimParams.battery_profile`` "realistic" | "sih") are described in fleet.sim.profiles and
fleet.sim.battery.

The face is narrow on purpose: it names only what other packages and the tests use (checked
with grep); everything else is fleet.sim's own (import it from its module inside fleet.sim).
Names load on first use.
"""

# The public face of fleet.sim, kept narrow by hand (see above): deploy/faces.py would list every
# public name of every module here.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.sim.autopilot import Autopilot
    from fleet.sim.battery import Battery
    from fleet.sim.dynamics import Setpoint
    from fleet.sim.faults import FaultSpec, FaultSpecError, parse_fault
    from fleet.sim.fleet import SimFleet, sim_specs_for
    from fleet.sim.inprocess import links_for
    from fleet.sim.inprocess_vehicle import InProcessFleet, InProcessVehicle
    from fleet.sim.offboard import global_setpoint, local_setpoint
    from fleet.sim.params import ParamStore, int_to_wire_float, wire_float_to_int
    from fleet.sim.px4 import Px4Mode
    from fleet.sim.telemetry import DEFAULT_RATES_HZ
    from fleet.sim.vehicle_core import SimVehicleSpec

__all__ = [
    "DEFAULT_RATES_HZ",
    "Autopilot",
    "Battery",
    "FaultSpec",
    "FaultSpecError",
    "InProcessFleet",
    "InProcessVehicle",
    "ParamStore",
    "Px4Mode",
    "Setpoint",
    "SimFleet",
    "SimVehicleSpec",
    "global_setpoint",
    "int_to_wire_float",
    "links_for",
    "local_setpoint",
    "parse_fault",
    "sim_specs_for",
    "wire_float_to_int",
]

_LAZY = {
    "DEFAULT_RATES_HZ": "fleet.sim.telemetry",
    "Autopilot": "fleet.sim.autopilot",
    "Battery": "fleet.sim.battery",
    "FaultSpec": "fleet.sim.faults",
    "FaultSpecError": "fleet.sim.faults",
    "InProcessFleet": "fleet.sim.inprocess_vehicle",
    "InProcessVehicle": "fleet.sim.inprocess_vehicle",
    "ParamStore": "fleet.sim.params",
    "Px4Mode": "fleet.sim.px4",
    "Setpoint": "fleet.sim.dynamics",
    "SimFleet": "fleet.sim.fleet",
    "SimVehicleSpec": "fleet.sim.vehicle_core",
    "global_setpoint": "fleet.sim.offboard",
    "int_to_wire_float": "fleet.sim.params",
    "links_for": "fleet.sim.inprocess",
    "local_setpoint": "fleet.sim.offboard",
    "parse_fault": "fleet.sim.faults",
    "sim_specs_for": "fleet.sim.fleet",
    "wire_float_to_int": "fleet.sim.params",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
