"""Value types of a fleet flight: events, results, tracking statistics, snapshots."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from fleet.config import FleetConfig, VehicleConfig
from fleet.errors import FleetError

if TYPE_CHECKING:
    from fleet.flight import FleetMission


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
class TrackingStats:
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
    # per vehicle: "landed" (disarmed on the ground) or what it is doing (fleet.flight_sequence.
    # vehicle_state), and the error that ended the flight after arming (None: no failure)
    vehicle_state: dict[str, str] = field(default_factory=dict)
    error: str | None = None
    # a plan with sorties (fleet.sorties): one row per sortie flown, and how many there were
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


def match_vehicles(plan: Any, fleet: FleetConfig) -> list[tuple[Any, VehicleConfig]]:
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


def build_result(m: FleetMission) -> FlightResult:
    from fleet.flight_sequence import vehicle_state
    landed = {vid: (not v.armed and not v.in_air) for vid, v in m.vehicles.items()}
    return FlightResult(
        phase=m.phase, landed=landed, captures_taken=m.captures.taken,
        captures_planned=m.captures.planned + m.sorties.captures_not_loaded(),
        min_separation_m=m.monitor.min_separation_m,
        tracking_rms_m={vid: t.rms_m for vid, t in m.tracking.items()},
        tracking_max_m={vid: t.max_m for vid, t in m.tracking.items()},
        capture_error_p95_m=m.captures.error_p95_m(),
        ticks=m.clock.stats.as_dict(), events=len(m.events),
        per_vehicle_captures={vid: (m.captures.done(vid),
                                    len(m.captures.per_vehicle[vid].captures))
                              for vid in m.ids},
        vehicle_state={vid: vehicle_state(m, vid) for vid in m.ids},
        error=next((str(e.data.get("error")) for e in m.events if e.kind == "safe_end"), None),
        sorties=list(m.sorties.figures), sorties_planned=m.sorties.n)


def _f(x: Any) -> Any:
    if isinstance(x, np.ndarray):
        return [round(float(v), 3) for v in x]
    return x


def build_snapshot(m: FleetMission) -> dict[str, Any]:
    st = m.clock.state()
    planned = m.planned_now()
    vehicles: dict[str, Any] = {}
    for vid, v in m.vehicles.items():
        pv = v.pos_vel_enu()
        lla = v.lla()
        err = None
        if pv is not None and vid in planned:
            err = float(np.linalg.norm(pv[0] - planned[vid]))
        vehicles[vid] = {
            "pos_enu": _f(pv[0]) if pv else None, "vel_enu": _f(pv[1]) if pv else None,
            "lat": lla[0] if lla else None, "lon": lla[1] if lla else None,
            "alt": lla[2] if lla else None,
            "yaw_rad": v.yaw_rad if math.isfinite(v.yaw_rad) else None,
            "battery_pct": v.battery_pct if math.isfinite(v.battery_pct) else None,
            "flight_mode": v.flight_mode, "armed": v.armed, "in_air": v.in_air,
            "link_ok": v.link_ok, "tracking_error_m": err,
            "captures_done": m.captures.done(vid) if vid in m.captures.per_vehicle else 0,
            "captures_planned": len(m.captures.per_vehicle[vid].captures)
            if vid in m.captures.per_vehicle else 0,
            "stream": m.stream.get(vid),
        }
    ms = m.monitor.min_separation_m
    tau = st.tau_s if m.phase in ("executing", "paused") else min(st.tau_s, m.duration_s)
    return {"mission_time_s": tau, "duration_s": m.duration_s, "clock_rate": st.rate,
            "phase": m.phase, "min_separation_m": ms if math.isfinite(ms) else None,
            "vehicles": vehicles}
