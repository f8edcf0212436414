"""reconfleet's fleet layer: fly a plan on real or simulated multicopters.

The public face for the daemon and the CLI:

- ``FleetMission`` (fleet.flight) flies a plan; ``RecoveryMission`` (fleet.recovery) takes back
  the vehicles of an interrupted one. Both are ``MissionHandle`` s (fleet.handle): connect,
  preflight, run; pause / resume / hold / abort / return_home / land while it runs;
  ``fleet_snapshot()`` (a frozen ``FleetSnapshot`` of ``VehicleSnapshot`` s) and ``snapshot()``
  (its JSON-ready dict); ``result()`` (``FlightResult``); close.
- ``FleetPhase`` (fleet.flight_state): the mission's phase, moved only along
  ``PHASE_TRANSITIONS``; ``FlightEvent`` what ``on_event`` callbacks receive.
- ``FleetError`` and its subclasses (fleet.errors), each with ``vehicle_id`` and ``reason``.

``FleetMission`` and ``RecoveryMission`` are imported on first use (they load MAVSDK), so
``import fleet`` stays light for the simulator's processes.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from fleet.errors import (
    CommandFailed,
    CommandTimeout,
    ConnectionFailed,
    FleetError,
    PreflightFailed,
    SafetyStop,
)
from fleet.flight_state import (
    PHASE_TRANSITIONS,
    TERMINAL_PHASES,
    FleetPhase,
    IllegalPhaseTransition,
)
from fleet.flight_types import FlightEvent, FlightResult
from fleet.handle import FleetSnapshot, MissionHandle, VehicleSnapshot

if TYPE_CHECKING:
    from fleet.flight import FleetMission
    from fleet.recovery import RecoveryMission

__all__ = ["PHASE_TRANSITIONS", "TERMINAL_PHASES", "CommandFailed", "CommandTimeout",
           "ConnectionFailed",
           "FleetError", "FleetMission", "FleetPhase", "FleetSnapshot", "FlightEvent",
           "FlightResult", "IllegalPhaseTransition", "MissionHandle", "PreflightFailed",
           "RecoveryMission", "SafetyStop", "VehicleSnapshot"]

_LAZY = {"FleetMission": "fleet.flight", "RecoveryMission": "fleet.recovery"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'fleet' has no attribute {name!r}")
