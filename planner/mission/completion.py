"""Did the planner reach its coverage target? The ``completion`` record of a plan file.

A plan cut short (a work or time budget, no progress, max_rounds) is written with ``complete``
False, its coverage, the target and the stop reason (planner.mission.outer_loop); ``fly`` and the
daemon's
``start`` refuse it unless the operator accepts it explicitly (planner.mission.flyable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Completion:
    """Did the planner reach its coverage target? coverage/target: fractions of the surface
    points with h' >= good_h; reason: why planning stopped."""

    complete: bool
    coverage: float
    target: float
    reason: str

    @classmethod
    def of(cls, coverage: float, target: float, reason: str) -> Completion:
        return cls(bool(coverage >= target), float(coverage), float(target), str(reason))

    def describe(self) -> str:
        what = "complete" if self.complete else "INCOMPLETE"
        return (f"{what}: coverage {self.coverage:.1%} of the {self.target:.0%} target "
                f"(stopped: {self.reason})")

    def to_dict(self) -> dict[str, Any]:
        return {"complete": self.complete, "coverage": self.coverage, "target": self.target,
                "reason": self.reason}


def _fraction(v: Any, name: str) -> float:
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise ValueError(f"completion.{name}: expected a finite number, got {v!r}")
    if not 0.0 <= v <= 1.0:
        raise ValueError(f"completion.{name}: {v} is outside [0, 1]")
    return float(v)


def completion_from_dict(c: Any) -> Completion:
    """Validate a plan file's ``completion`` object; ValueError naming the field."""
    if not isinstance(c, dict):
        raise ValueError("completion: expected an object")
    missing = [k for k in ("complete", "coverage", "target", "reason") if k not in c]
    if missing:
        raise ValueError(f"completion: missing {', '.join(repr(k) for k in missing)}")
    if not isinstance(c["complete"], bool):
        raise ValueError(f"completion.complete: expected true or false, got {c['complete']!r}")
    if not isinstance(c["reason"], str):
        raise ValueError("completion.reason: expected a string")
    cov, target = _fraction(c["coverage"], "coverage"), _fraction(c["target"], "target")
    if c["complete"] and cov < target:
        raise ValueError(f"completion: marked complete but coverage {cov} < target {target}")
    return Completion(c["complete"], cov, target, c["reason"])
