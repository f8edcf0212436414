"""What keeps the vehicles safe: the plan gate, preflight (with the single-autopilot guard), live
monitor, dead-man.

Modules: deadman, monitor, plan_gate, preflight, single_autopilot.
"""

# The public face of fleet.safety: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.safety.deadman import HOLD_JOIN_S, DeadMan, Gate, Holdable
    from fleet.safety.monitor import (
        Action,
        MonitorEvent,
        SafetyMonitor,
        VehicleSample,
        pairwise_separation,
        reference_pairwise_separation,
    )
    from fleet.safety.plan_gate import gate_in_worker, gate_plan, gate_request
    from fleet.safety.preflight import (
        FAILSAFE_PARAMS,
        OFFBOARD_LOSS_HOLD,
        OFFBOARD_LOSS_T_TOLERANCE_S,
        RC_LOSS_EXCEPT_OFFBOARD_BIT,
        FailsafeParam,
        battery_reasons,
        check_vehicle,
        home_offset_m,
    )
    from fleet.safety.single_autopilot import (
        HEARTBEAT_SLACK,
        WatchMargin,
        duplicates_heard,
        evidence_of,
        impossible_steps,
        last_clean_report,
        raise_if_duplicates,
        read_watch,
        reference_impossible_steps,
        report_positions_m,
        start_watch,
        start_watches,
        steps_threshold,
        stop_watches,
        wait_window,
        window_left_s,
    )

__all__ = [
    "FAILSAFE_PARAMS",
    "HEARTBEAT_SLACK",
    "HOLD_JOIN_S",
    "OFFBOARD_LOSS_HOLD",
    "OFFBOARD_LOSS_T_TOLERANCE_S",
    "RC_LOSS_EXCEPT_OFFBOARD_BIT",
    "Action",
    "DeadMan",
    "FailsafeParam",
    "Gate",
    "Holdable",
    "MonitorEvent",
    "SafetyMonitor",
    "VehicleSample",
    "WatchMargin",
    "battery_reasons",
    "check_vehicle",
    "duplicates_heard",
    "evidence_of",
    "gate_in_worker",
    "gate_plan",
    "gate_request",
    "home_offset_m",
    "impossible_steps",
    "last_clean_report",
    "pairwise_separation",
    "raise_if_duplicates",
    "read_watch",
    "reference_impossible_steps",
    "reference_pairwise_separation",
    "report_positions_m",
    "start_watch",
    "start_watches",
    "steps_threshold",
    "stop_watches",
    "wait_window",
    "window_left_s",
]

_LAZY = {
    "FAILSAFE_PARAMS": "fleet.safety.preflight",
    "HEARTBEAT_SLACK": "fleet.safety.single_autopilot",
    "HOLD_JOIN_S": "fleet.safety.deadman",
    "OFFBOARD_LOSS_HOLD": "fleet.safety.preflight",
    "OFFBOARD_LOSS_T_TOLERANCE_S": "fleet.safety.preflight",
    "RC_LOSS_EXCEPT_OFFBOARD_BIT": "fleet.safety.preflight",
    "Action": "fleet.safety.monitor",
    "DeadMan": "fleet.safety.deadman",
    "FailsafeParam": "fleet.safety.preflight",
    "Gate": "fleet.safety.deadman",
    "Holdable": "fleet.safety.deadman",
    "MonitorEvent": "fleet.safety.monitor",
    "SafetyMonitor": "fleet.safety.monitor",
    "VehicleSample": "fleet.safety.monitor",
    "WatchMargin": "fleet.safety.single_autopilot",
    "battery_reasons": "fleet.safety.preflight",
    "check_vehicle": "fleet.safety.preflight",
    "duplicates_heard": "fleet.safety.single_autopilot",
    "evidence_of": "fleet.safety.single_autopilot",
    "gate_in_worker": "fleet.safety.plan_gate",
    "gate_plan": "fleet.safety.plan_gate",
    "gate_request": "fleet.safety.plan_gate",
    "home_offset_m": "fleet.safety.preflight",
    "impossible_steps": "fleet.safety.single_autopilot",
    "last_clean_report": "fleet.safety.single_autopilot",
    "pairwise_separation": "fleet.safety.monitor",
    "raise_if_duplicates": "fleet.safety.single_autopilot",
    "read_watch": "fleet.safety.single_autopilot",
    "reference_impossible_steps": "fleet.safety.single_autopilot",
    "reference_pairwise_separation": "fleet.safety.monitor",
    "report_positions_m": "fleet.safety.single_autopilot",
    "start_watch": "fleet.safety.single_autopilot",
    "start_watches": "fleet.safety.single_autopilot",
    "steps_threshold": "fleet.safety.single_autopilot",
    "stop_watches": "fleet.safety.single_autopilot",
    "wait_window": "fleet.safety.single_autopilot",
    "window_left_s": "fleet.safety.single_autopilot",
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
