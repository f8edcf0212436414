"""Value types of a fleet flight: events, results, tracking statistics; plan-fleet matching."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.errors import FleetError
from fleet.link.config import FleetConfig, VehicleConfig

if TYPE_CHECKING:
    from planner.io import Plan, VehiclePlan


@dataclass(frozen=True)
class FlightEvent:
    """A phase change, warning, separation or failsafe event. ``t_s`` is mission time."""

    kind: str
    message: str
    vehicle_id: str | None
    data: dict[str, Any]
    t_s: float

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass
class _TrackingStats:
    """Distance between telemetry and the planned position, sampled at the monitor rate."""

    n: int = 0
    sum_sq: float = 0.0
    max_m: float = 0.0

    def add(self, err_m: float) -> None:
        if math.isfinite(err_m):
            self.n += 1
            self.sum_sq += err_m * err_m
            self.max_m = max(self.max_m, err_m)

    @property
    def rms_m(self) -> float:
        return math.sqrt(self.sum_sq / self.n) if self.n else math.nan


@dataclass
class FlightResult:
    phase: str
    landed: dict[str, bool]
    captures_taken: int
    captures_planned: int
    min_separation_m: float
    tracking_rms_m: dict[str, float]
    tracking_max_m: dict[str, float]
    capture_error_p95_m: float
    ticks: dict[str, float]
    events: int = 0
    per_vehicle_captures: dict[str, tuple[int, int]] = field(default_factory=dict)
    # per vehicle: "landed" (disarmed on the ground) or what it is doing (fleet.mission.sequence.
    # vehicle_state), and the error that ended the flight after arming (None: no failure)
    vehicle_state: dict[str, str] = field(default_factory=dict)
    error: str | None = None
    # a plan with sorties (fleet.mission.sorties): one row per sortie flown, and how many there were
    sorties: list[dict[str, Any]] = field(default_factory=list)
    sorties_planned: int = 1

    @property
    def success(self) -> bool:
        return (self.phase == "landed" and all(self.landed.values())
                and self.captures_taken == self.captures_planned)

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["success"] = self.success
        finite = [x for x in self.tracking_rms_m.values() if math.isfinite(x)]
        d["tracking_rms_m_overall"] = float(np.sqrt(np.mean(np.square(finite)))) if finite \
            else None
        return d


def match_vehicles(plan: Plan, fleet: FleetConfig) -> list[tuple[VehiclePlan, VehicleConfig]]:
    """Pair plan vehicles with configured vehicles: by id when every plan id is configured,
    otherwise by order when the counts agree; anything else is an error."""
    by_id = {v.id: v for v in fleet.vehicles}
    pvs = list(plan.vehicles)
    if not pvs:
        raise FleetError("the plan has no vehicles")
    if all(str(vp.id) in by_id for vp in pvs):
        return [(vp, by_id[str(vp.id)]) for vp in pvs]
    if len(pvs) == len(fleet.vehicles):
        return list(zip(pvs, fleet.vehicles, strict=True))
    raise FleetError(f"the plan has {len(pvs)} vehicles ({', '.join(str(v.id) for v in pvs)}) "
                     f"but the fleet config has {len(fleet.vehicles)} "
                     f"({', '.join(by_id)}) and the ids do not match")
