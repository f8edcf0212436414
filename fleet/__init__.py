"""reconfleet's fleet layer: fly a plan on real or simulated multicopters.

The public face for the daemon and the CLI:

- ``FleetMission`` (fleet.mission.fleet_mission) flies a plan; ``RecoveryMission``
(fleet.mission.recovery) takes back
  the vehicles of an interrupted one. Both are ``MissionHandle`` s (fleet.mission.handle): connect,
  preflight, run; pause / resume / hold / abort / return_home / land while it runs;
  ``fleet_snapshot()`` (a frozen ``FleetSnapshot`` of ``VehicleSnapshot`` s) and ``snapshot()``
  (its JSON-ready dict); ``result()`` (``FlightResult``); close.
- ``FleetPhase`` (fleet.mission.state): the mission's phase, moved only along
  ``PHASE_TRANSITIONS``; ``FlightEvent`` what ``on_event`` callbacks receive.
- ``FleetError`` and its subclasses (fleet.errors), each with ``vehicle_id`` and ``reason``
  (``DuplicateAutopilot``: the preflight heard two autopilots with one vehicle's system id).

``FleetMission`` and ``RecoveryMission`` are imported on first use (they load MAVSDK), so
``import fleet`` stays light for the simulator's processes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from fleet.errors import (
    CommandFailed,
    CommandTimeout,
    ConnectionFailed,
    DuplicateAutopilot,
    FleetError,
    PreflightFailed,
    SafetyStop,
)
from fleet.mission.handle import FleetSnapshot, MissionHandle, VehicleSnapshot
from fleet.mission.state import (
    PHASE_TRANSITIONS,
    TERMINAL_PHASES,
    FleetPhase,
    IllegalPhaseTransition,
)
from fleet.mission.types import FlightEvent, FlightResult

if TYPE_CHECKING:
    from fleet.mission.fleet_mission import FleetMission
    from fleet.mission.recovery import RecoveryMission

__all__ = ["PHASE_TRANSITIONS", "TERMINAL_PHASES", "CommandFailed", "CommandTimeout",
           "ConnectionFailed", "DuplicateAutopilot",
           "FleetError", "FleetMission", "FleetPhase", "FleetSnapshot", "FlightEvent",
           "FlightResult", "IllegalPhaseTransition", "MissionHandle", "PreflightFailed",
           "RecoveryMission", "SafetyStop", "VehicleSnapshot"]

_LAZY = {"FleetMission": "fleet.mission.fleet_mission", "RecoveryMission": "fleet.mission.recovery"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fleet' has no attribute {name!r}")
