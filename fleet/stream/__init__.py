"""Plan -> timed setpoints: the mission clock, setpoint generation, feed-forward.

Modules: clock, feedforward, setpoints.
"""

# The public face of fleet.stream: written by faces.py (kept outside the repository); re-run
# it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.stream.clock import (
        Clock,
        ClockState,
        FakeTime,
        MonotonicTime,
        Tick,
        TickStats,
        TimeSource,
        percentile,
    )
    from fleet.stream.feedforward import read_feed_forward, sih_drag_per_s, velocity_d_gain
    from fleet.stream.setpoints import (
        FleetSetpoints,
        LegPath,
        Setpoint,
        SetpointGenerator,
        Trajectory,
        kinematics_at,
        leg_duration_s,
    )

__all__ = [
    "Clock",
    "ClockState",
    "FakeTime",
    "FleetSetpoints",
    "LegPath",
    "MonotonicTime",
    "Setpoint",
    "SetpointGenerator",
    "Tick",
    "TickStats",
    "TimeSource",
    "Trajectory",
    "kinematics_at",
    "leg_duration_s",
    "percentile",
    "read_feed_forward",
    "sih_drag_per_s",
    "velocity_d_gain",
]

_LAZY = {
    "Clock": "fleet.stream.clock",
    "ClockState": "fleet.stream.clock",
    "FakeTime": "fleet.stream.clock",
    "FleetSetpoints": "fleet.stream.setpoints",
    "LegPath": "fleet.stream.setpoints",
    "MonotonicTime": "fleet.stream.clock",
    "Setpoint": "fleet.stream.setpoints",
    "SetpointGenerator": "fleet.stream.setpoints",
    "Tick": "fleet.stream.clock",
    "TickStats": "fleet.stream.clock",
    "TimeSource": "fleet.stream.clock",
    "Trajectory": "fleet.stream.setpoints",
    "kinematics_at": "fleet.stream.setpoints",
    "leg_duration_s": "fleet.stream.setpoints",
    "percentile": "fleet.stream.clock",
    "read_feed_forward": "fleet.stream.feedforward",
    "sih_drag_per_s": "fleet.stream.feedforward",
    "velocity_d_gain": "fleet.stream.feedforward",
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
