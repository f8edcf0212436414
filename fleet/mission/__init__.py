"""FleetMission: flying a plan on the fleet, its phases, captures, records, recovery.

Modules: captures, commands, connect, core, dropout, fleet_mission, handle, operator_requests,
phases, records, recovery, rejoin, report, sequence, sorties, state, types, vehicle_run, watch.
"""

# The public face of fleet.mission: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.mission.capture_closest import (
        GRID_STEP_S,
        capture_window_tau,
        closest_capture_time,
        closest_time,
    )
    from fleet.mission.captures import wall_time_of
    from fleet.mission.commands import TAKEOFF_REFUSAL
    from fleet.mission.core import MissionCore
    from fleet.mission.dropout import enabled
    from fleet.mission.fleet_mission import FleetMission
    from fleet.mission.flight_watch import (
        WATCHED,
        check_links,
        on_duplicate,
        recorded_steps,
        twins_down,
        watch_enabled,
        watch_in_flight,
    )
    from fleet.mission.handle import FleetSnapshot, MissionHandle, VehicleSnapshot
    from fleet.mission.operator_requests import OperatorRequests
    from fleet.mission.phases import enter_offboard
    from fleet.mission.planning_worker import InlinePlanningExecutor
    from fleet.mission.records import (
        CAPTURE_FIELDS,
        MissionRecorder,
        find_unfinished,
        os_error_text,
    )
    from fleet.mission.recovery import RecoveryMission, vehicle_report
    from fleet.mission.recovery_guard import check_recovered, start_watch
    from fleet.mission.rejoin import airborne_checks
    from fleet.mission.replanner import LocalReplanner
    from fleet.mission.report import NEVER_ANSWERED_STATE
    from fleet.mission.setpoint_round import PreparedRound
    from fleet.mission.sortie_resume import read_swap, resume_in_swap
    from fleet.mission.state import (
        PHASE_TRANSITIONS,
        TERMINAL_PHASES,
        FleetPhase,
        IllegalPhaseTransition,
        check_transition,
    )
    from fleet.mission.takeover import check, started
    from fleet.mission.tracking_correction import FULL_RATE, make_correction, update_corrections
    from fleet.mission.types import FlightEvent, FlightResult, match_vehicles
    from fleet.mission.vehicle_run import StreamMode

__all__ = [
    "CAPTURE_FIELDS",
    "FULL_RATE",
    "GRID_STEP_S",
    "NEVER_ANSWERED_STATE",
    "PHASE_TRANSITIONS",
    "TAKEOFF_REFUSAL",
    "TERMINAL_PHASES",
    "WATCHED",
    "FleetMission",
    "FleetPhase",
    "FleetSnapshot",
    "FlightEvent",
    "FlightResult",
    "IllegalPhaseTransition",
    "InlinePlanningExecutor",
    "LocalReplanner",
    "MissionCore",
    "MissionHandle",
    "MissionRecorder",
    "OperatorRequests",
    "PreparedRound",
    "RecoveryMission",
    "StreamMode",
    "VehicleSnapshot",
    "airborne_checks",
    "capture_window_tau",
    "check",
    "check_links",
    "check_recovered",
    "check_transition",
    "closest_capture_time",
    "closest_time",
    "enabled",
    "enter_offboard",
    "find_unfinished",
    "make_correction",
    "match_vehicles",
    "on_duplicate",
    "os_error_text",
    "read_swap",
    "recorded_steps",
    "resume_in_swap",
    "start_watch",
    "started",
    "twins_down",
    "update_corrections",
    "vehicle_report",
    "wall_time_of",
    "watch_enabled",
    "watch_in_flight",
]

_LAZY = {
    "CAPTURE_FIELDS": "fleet.mission.records",
    "FULL_RATE": "fleet.mission.tracking_correction",
    "GRID_STEP_S": "fleet.mission.capture_closest",
    "NEVER_ANSWERED_STATE": "fleet.mission.report",
    "PHASE_TRANSITIONS": "fleet.mission.state",
    "TAKEOFF_REFUSAL": "fleet.mission.commands",
    "TERMINAL_PHASES": "fleet.mission.state",
    "WATCHED": "fleet.mission.flight_watch",
    "FleetMission": "fleet.mission.fleet_mission",
    "FleetPhase": "fleet.mission.state",
    "FleetSnapshot": "fleet.mission.handle",
    "FlightEvent": "fleet.mission.types",
    "FlightResult": "fleet.mission.types",
    "IllegalPhaseTransition": "fleet.mission.state",
    "InlinePlanningExecutor": "fleet.mission.planning_worker",
    "LocalReplanner": "fleet.mission.replanner",
    "MissionCore": "fleet.mission.core",
    "MissionHandle": "fleet.mission.handle",
    "MissionRecorder": "fleet.mission.records",
    "OperatorRequests": "fleet.mission.operator_requests",
    "PreparedRound": "fleet.mission.setpoint_round",
    "RecoveryMission": "fleet.mission.recovery",
    "StreamMode": "fleet.mission.vehicle_run",
    "VehicleSnapshot": "fleet.mission.handle",
    "airborne_checks": "fleet.mission.rejoin",
    "capture_window_tau": "fleet.mission.capture_closest",
    "check": "fleet.mission.takeover",
    "check_links": "fleet.mission.flight_watch",
    "check_recovered": "fleet.mission.recovery_guard",
    "check_transition": "fleet.mission.state",
    "closest_capture_time": "fleet.mission.capture_closest",
    "closest_time": "fleet.mission.capture_closest",
    "enabled": "fleet.mission.dropout",
    "enter_offboard": "fleet.mission.phases",
    "find_unfinished": "fleet.mission.records",
    "make_correction": "fleet.mission.tracking_correction",
    "match_vehicles": "fleet.mission.types",
    "on_duplicate": "fleet.mission.flight_watch",
    "os_error_text": "fleet.mission.records",
    "read_swap": "fleet.mission.sortie_resume",
    "recorded_steps": "fleet.mission.flight_watch",
    "resume_in_swap": "fleet.mission.sortie_resume",
    "start_watch": "fleet.mission.recovery_guard",
    "started": "fleet.mission.takeover",
    "twins_down": "fleet.mission.flight_watch",
    "update_corrections": "fleet.mission.tracking_correction",
    "vehicle_report": "fleet.mission.recovery",
    "wall_time_of": "fleet.mission.captures",
    "watch_enabled": "fleet.mission.flight_watch",
    "watch_in_flight": "fleet.mission.flight_watch",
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
