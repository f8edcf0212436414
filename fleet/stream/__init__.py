"""Plan -> timed setpoints: the mission clock, setpoint generation, feed-forward.

Modules: clock, feedforward, setpoints.
"""

# The public face of fleet.stream: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.stream.clock import Clock, ClockState, Tick
    from fleet.stream.fast_eval import ORDERS, ROWS, Kinematics, QuinticKinematics
    from fleet.stream.feedforward import read_feed_forward, sih_drag_per_s, velocity_d_gain
    from fleet.stream.off_beat import BEAT_PHASE, MID_PERIOD, OffBeat
    from fleet.stream.send_gate import SendGate
    from fleet.stream.setpoint_correction import MAX_STEP_S, TrackingCorrection
    from fleet.stream.setpoints import (
        FleetSetpoints,
        LegPath,
        Setpoint,
        SetpointGenerator,
        Trajectory,
        kinematics_at,
        leg_duration_s,
    )
    from fleet.stream.thread_priority import (
        RT_PRIORITY_MAX,
        RT_PRIORITY_MIN,
        SchedPolicy,
        raise_other_threads,
        raise_thread_priority,
        restore_other_threads,
    )
    from fleet.stream.tick_stats import TickStats, percentile
    from fleet.stream.ticker import JOIN_PERIODS, TickThread
    from fleet.stream.time_source import FakeTime, MonotonicTime, TimeSource
    from fleet.stream.virtual_time import VIRTUAL_EPOCH_S, VirtualTime, VirtualTimeLoop, run_virtual
    from fleet.stream.waits import wait_for_condition

__all__ = [
    "BEAT_PHASE",
    "JOIN_PERIODS",
    "MAX_STEP_S",
    "MID_PERIOD",
    "ORDERS",
    "ROWS",
    "RT_PRIORITY_MAX",
    "RT_PRIORITY_MIN",
    "VIRTUAL_EPOCH_S",
    "Clock",
    "ClockState",
    "FakeTime",
    "FleetSetpoints",
    "Kinematics",
    "LegPath",
    "MonotonicTime",
    "OffBeat",
    "QuinticKinematics",
    "SchedPolicy",
    "SendGate",
    "Setpoint",
    "SetpointGenerator",
    "Tick",
    "TickStats",
    "TickThread",
    "TimeSource",
    "TrackingCorrection",
    "Trajectory",
    "VirtualTime",
    "VirtualTimeLoop",
    "kinematics_at",
    "leg_duration_s",
    "percentile",
    "raise_other_threads",
    "raise_thread_priority",
    "read_feed_forward",
    "restore_other_threads",
    "run_virtual",
    "sih_drag_per_s",
    "velocity_d_gain",
    "wait_for_condition",
]

_LAZY = {
    "BEAT_PHASE": "fleet.stream.off_beat",
    "JOIN_PERIODS": "fleet.stream.ticker",
    "MAX_STEP_S": "fleet.stream.setpoint_correction",
    "MID_PERIOD": "fleet.stream.off_beat",
    "ORDERS": "fleet.stream.fast_eval",
    "ROWS": "fleet.stream.fast_eval",
    "RT_PRIORITY_MAX": "fleet.stream.thread_priority",
    "RT_PRIORITY_MIN": "fleet.stream.thread_priority",
    "VIRTUAL_EPOCH_S": "fleet.stream.virtual_time",
    "Clock": "fleet.stream.clock",
    "ClockState": "fleet.stream.clock",
    "FakeTime": "fleet.stream.time_source",
    "FleetSetpoints": "fleet.stream.setpoints",
    "Kinematics": "fleet.stream.fast_eval",
    "LegPath": "fleet.stream.setpoints",
    "MonotonicTime": "fleet.stream.time_source",
    "OffBeat": "fleet.stream.off_beat",
    "QuinticKinematics": "fleet.stream.fast_eval",
    "SchedPolicy": "fleet.stream.thread_priority",
    "SendGate": "fleet.stream.send_gate",
    "Setpoint": "fleet.stream.setpoints",
    "SetpointGenerator": "fleet.stream.setpoints",
    "Tick": "fleet.stream.clock",
    "TickStats": "fleet.stream.tick_stats",
    "TickThread": "fleet.stream.ticker",
    "TimeSource": "fleet.stream.time_source",
    "TrackingCorrection": "fleet.stream.setpoint_correction",
    "Trajectory": "fleet.stream.setpoints",
    "VirtualTime": "fleet.stream.virtual_time",
    "VirtualTimeLoop": "fleet.stream.virtual_time",
    "kinematics_at": "fleet.stream.setpoints",
    "leg_duration_s": "fleet.stream.setpoints",
    "percentile": "fleet.stream.tick_stats",
    "raise_other_threads": "fleet.stream.thread_priority",
    "raise_thread_priority": "fleet.stream.thread_priority",
    "read_feed_forward": "fleet.stream.feedforward",
    "restore_other_threads": "fleet.stream.thread_priority",
    "run_virtual": "fleet.stream.virtual_time",
    "sih_drag_per_s": "fleet.stream.feedforward",
    "velocity_d_gain": "fleet.stream.feedforward",
    "wait_for_condition": "fleet.stream.waits",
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
