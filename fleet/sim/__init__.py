"""Simulated PX4-compatible multicopters speaking MAVLink 2 over UDP on 127.0.0.1.

Public API: ``SimFleet``, ``SimVehicleSpec``, ``sim_specs_for``, ``SimVehicle`` (handles with
fault injection and true state), ``FaultSpec`` / ``parse_fault``, ``Px4Mode``.
Timing and battery profiles (``SimParams.timing_profile`` "px4_sih" | "fast",
``SimParams.battery_profile`` "realistic" | "sih") are described in fleet.sim.profiles and
fleet.sim.battery.

In process, without UDP or MAVSDK (virtual-time tests): ``fleet.sim.inprocess_vehicle.
InProcessFleet`` steps the same autopilot from a ``TimeSource``, ``fleet.sim.inprocess.links_for``
gives a mission its ``VehicleLink`` s to it (not imported here: they load MAVSDK's types).
"""

from fleet.sim.faults import FAULT_KINDS, FaultSpec, FaultSpecError, parse_fault
from fleet.sim.fleet import SimFleet, sim_specs_for
from fleet.sim.px4 import Px4Mode
from fleet.sim.vehicle import SimVehicle, SimVehicleSpec, TrueState

__all__ = [
    "FAULT_KINDS",
    "FaultSpec",
    "FaultSpecError",
    "Px4Mode",
    "SimFleet",
    "SimVehicle",
    "SimVehicleSpec",
    "TrueState",
    "parse_fault",
    "sim_specs_for",
]
