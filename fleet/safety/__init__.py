"""What keeps the vehicles safe: the plan gate, preflight, live monitor, dead-man.

Modules: deadman, monitor, plan_gate, preflight.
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

__all__ = [
    "FAILSAFE_PARAMS",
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
    "battery_reasons",
    "check_vehicle",
    "gate_in_worker",
    "gate_plan",
    "gate_request",
    "home_offset_m",
    "pairwise_separation",
    "reference_pairwise_separation",
]

_LAZY = {
    "FAILSAFE_PARAMS": "fleet.safety.preflight",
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
    "battery_reasons": "fleet.safety.preflight",
    "check_vehicle": "fleet.safety.preflight",
    "gate_in_worker": "fleet.safety.plan_gate",
    "gate_plan": "fleet.safety.plan_gate",
    "gate_request": "fleet.safety.plan_gate",
    "home_offset_m": "fleet.safety.preflight",
    "pairwise_separation": "fleet.safety.monitor",
    "reference_pairwise_separation": "fleet.safety.monitor",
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
