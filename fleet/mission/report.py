"""What a fleet mission reports about itself: the ``FleetSnapshot`` (fleet.mission.handle) at an
instant, the ``FlightResult`` at the end, and each vehicle's state word for both."""

from __future__ import annotations

import numpy as np

from fleet.link.protocol import VehicleLink
from fleet.mission.battery_return import _battery_status
from fleet.mission.core import MissionCore
from fleet.mission.dropout import _status as dropout_status
from fleet.mission.handle import FleetSnapshot, VehicleSnapshot, _finite_or_none
from fleet.mission.state import FleetPhase
from fleet.mission.types import FlightResult
from planner.arrays import FloatArray

#: the state word of a vehicle whose telemetry never came (its defaults read as disarmed)
NEVER_ANSWERED_STATE = "not connected (never answered: left to its own failsafe)"


def vehicle_state(v: VehicleLink) -> str:
    """``landed`` (seen disarmed on the ground), else what the vehicle is doing, for reports."""
    if v.latest("armed") is None or v.latest("in_air") is None:
        return NEVER_ANSWERED_STATE
    if not v.armed and not v.in_air:
        return "landed"
    where = "in the air" if v.in_air else "armed on the ground"
    link = "" if v.link_ok else ", no link"
    return f"{where} (mode {v.flight_mode}{link})"


def _xyz(x: FloatArray | None) -> tuple[float, float, float] | None:
    return None if x is None else (float(x[0]), float(x[1]), float(x[2]))


def _build_snapshot(m: MissionCore) -> FleetSnapshot:
    """The mission now (telemetry, plan, monitor, captures)."""
    st = m.clock.state()
    planned = m.planned_now()
    vehicles: dict[str, VehicleSnapshot] = {}
    for vid, v in m.vehicles.items():
        pv = v.pos_vel_enu()
        lla = v.lla()
        err = None
        if pv is not None and vid in planned:
            err = float(np.linalg.norm(pv[0] - planned[vid]))
        caps = m.captures.per_vehicle.get(vid)
        vehicles[vid] = VehicleSnapshot(
            vehicle_id=vid, pos_enu=_xyz(pv[0]) if pv else None,
            vel_enu=_xyz(pv[1]) if pv else None,
            lat_deg=lla[0] if lla else None, lon_deg=lla[1] if lla else None,
            alt_m=lla[2] if lla else None, yaw_rad=_finite_or_none(v.yaw_rad),
            battery_pct=_finite_or_none(v.battery_pct), flight_mode=v.flight_mode,
            armed=v.armed, in_air=v.in_air, link_ok=v.link_ok, tracking_error_m=err,
            captures_done=m.captures.done(vid) if caps is not None else 0,
            captures_planned=len(caps.captures) if caps is not None else 0,
            stream=None if m.runs[vid].stream is None else str(m.runs[vid].stream),
            position_age_s=v.age_s("position_velocity_ned"),
            under_control=m.runs[vid].controllable, failsafe_active=v.failsafe_active)
    flying = m.phase in (FleetPhase.EXECUTING, FleetPhase.PAUSED)
    tau = st.tau_s if flying else min(st.tau_s, m.duration_s)
    return FleetSnapshot(
        phase=m.phase, mission_time_s=tau, duration_s=m.duration_s, clock_rate=st.rate,
        min_separation_m=_finite_or_none(m.monitor.min_separation_m), vehicles=vehicles,
        captures_taken=m.captures.taken, captures_planned=m.captures.planned,
        blocking=tuple(m.monitor.blocking_reasons()),
        dropout={**dropout_status(m), "battery_returns": _battery_status(m)}
        if m.dropped else None,
        sortie=m.sorties.index + 1 if m.sorties.n > 1 else None,
        duplicate_autopilot={vid: ev.describe() for vid, ev in m.duplicates.items()})


def _build_result(m: MissionCore) -> FlightResult:
    """The flight's result (landed per vehicle, captures, separation, tracking, ticks)."""
    landed = {vid: vehicle_state(v) == "landed" for vid, v in m.vehicles.items()}
    return FlightResult(
        phase=m.phase.value, landed=landed, captures_taken=m.captures.taken,
        captures_planned=m.captures.planned + m.sorties.captures_not_loaded()
        + m.captures_not_flown,
        min_separation_m=m.monitor.min_separation_m,
        tracking_rms_m={vid: r.tracking.rms_m for vid, r in m.runs.items()},
        tracking_max_m={vid: r.tracking.max_m for vid, r in m.runs.items()},
        capture_error_p95_m=m.captures.error_p95_m(),
        ticks=m.clock.stats.as_dict(), events=len(m.events),
        per_vehicle_captures={vid: (m.captures.done(vid),
                                    len(m.captures.per_vehicle[vid].captures))
                              for vid in m.ids},
        vehicle_state={vid: vehicle_state(m.vehicles[vid]) for vid in m.ids},
        error=next((str(e.data.get("error")) for e in m.events if e.kind == "safe_end"), None),
        sorties=list(m.sorties.figures), sorties_planned=m.sorties.n)
