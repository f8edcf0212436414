"""The payloads the daemon publishes, built from plain data (pure functions).

``build_*`` return the typed models of daemon.wire.models (``reconfleet.status/1``,
``reconfleet.telemetry/1``, ``reconfleet.progress/1``, ``reconfleet.event/1``; examples in the
README); the ``*_payload`` functions return their JSON objects (``WirePayload.wire()``).
Input snapshots follow
``fleet.mission.fleet_mission.FleetMission.snapshot()``: ``mission_time_s``, ``clock_rate``,
``phase``,
``min_separation_m`` and ``vehicles[id]`` with ``pos_enu``, ``lat``/``lon``/``alt``, ``vel_enu``,
``yaw_rad``, ``battery_pct``, ``flight_mode``, ``armed``, ``in_air``, ``link_ok``,
``tracking_error_m``, ``captures_done``, ``captures_planned``. Missing values become null.
"""

from __future__ import annotations

import math
import time
from typing import Any

from daemon.service.state import vehicle_state
from daemon.wire.models import (
    CaptureProgress,
    EventPayload,
    Level,
    ProgressPayload,
    StatusPayload,
    TelemetryPayload,
    VehicleCaptures,
    VehicleStatus,
)


def _num(x: Any, nd: int = 3) -> float | None:
    try:
        f = float(x)
    except (TypeError, ValueError):
        return None
    return round(f, nd) if math.isfinite(f) else None


def _vec(x: Any, nd: int = 3) -> list[float | None] | None:
    if x is None:
        return None
    try:
        return [_num(v, nd) for v in list(x)[:3]]
    except TypeError:
        return None


def vehicles_of(snapshot: dict[str, Any] | None) -> dict[str, dict[str, Any]]:
    if not snapshot:
        return {}
    v = snapshot.get("vehicles") or {}
    if isinstance(v, list):
        return {str(x.get("id") or x.get("vehicle_id")): x for x in v if isinstance(x, dict)}
    return {str(k): x for k, x in v.items() if isinstance(x, dict)}


def link_quality(v: dict[str, Any]) -> float | None:
    """0..1: the fleet's own figure if it has one, else 1 with link, 0 without."""
    q = v.get("link_quality")
    if q is not None:
        return _num(q)
    if "link_ok" in v:
        return 1.0 if v.get("link_ok") else 0.0
    return None


def build_telemetry(vehicle_id: str, v: dict[str, Any], mission_time_s: float | None,
                    seq: int, t_daemon_unix: float) -> TelemetryPayload:
    yaw = _num(v.get("yaw_rad"), 4)
    lat = v.get("lat", v.get("lat_deg"))
    lon = v.get("lon", v.get("lon_deg"))
    alt = v.get("alt", v.get("alt_m"))
    return TelemetryPayload(
        vehicle_id=vehicle_id,
        seq=seq,
        t_daemon_unix=t_daemon_unix,
        t_sample_unix=_num(v.get("t_unix"), 4),
        mission_time_s=_num(mission_time_s),
        lat_deg=_num(lat, 8),
        lon_deg=_num(lon, 8),
        alt_m=_num(alt),
        pos_enu_m=_vec(v.get("pos_enu")),
        vel_enu_mps=_vec(v.get("vel_enu")),
        yaw_rad=yaw,
        heading_deg=None if yaw is None else round(math.degrees(yaw) % 360.0, 2),
        battery_pct=_num(v.get("battery_pct"), 1),
        flight_mode=v.get("flight_mode"),
        armed=v.get("armed"),
        in_air=v.get("in_air"),
        link_ok=v.get("link_ok"),
        link_quality=link_quality(v),
        tracking_error_m=_num(v.get("tracking_error_m")),
        state=vehicle_state(v),
    )


def telemetry_payload(vehicle_id: str, v: dict[str, Any], mission_time_s: float | None,
                      seq: int, t_daemon_unix: float) -> dict[str, Any]:
    """``build_telemetry`` as its JSON object."""
    return build_telemetry(vehicle_id, v, mission_time_s, seq, t_daemon_unix).wire()


def separation_now_m(vehicles: dict[str, dict[str, Any]]) -> float | None:
    """Smallest distance between two airborne vehicles right now (plan ENU), None if < 2."""
    pts = []
    for v in vehicles.values():
        p = v.get("pos_enu")
        if p is not None and v.get("in_air", True) and v.get("link_ok", True):
            try:
                pts.append([float(p[0]), float(p[1]), float(p[2])])
            except (TypeError, ValueError, IndexError):
                continue
    best = math.inf
    for i in range(len(pts)):
        for j in range(i + 1, len(pts)):
            best = min(best, math.dist(pts[i], pts[j]))
    return _num(best) if math.isfinite(best) else None


def vehicle_summary(v: dict[str, Any]) -> VehicleStatus:
    done, planned = v.get("captures_done"), v.get("captures_planned")
    return VehicleStatus(
        state=vehicle_state(v),
        connected=bool(v.get("link_ok", False)),
        flight_mode=v.get("flight_mode"),
        armed=v.get("armed"),
        in_air=v.get("in_air"),
        battery_pct=_num(v.get("battery_pct"), 1),
        captures_done=None if done is None else int(done),
        captures_planned=None if planned is None else int(planned),
    )


def build_status(*, fleet_id: str, zid: str, seq: int, state: str, since_unix: float,
                 reason: str, aborting: bool, snapshot: dict[str, Any] | None,
                 vehicle_ids: list[str], mission_id: str | None, plan: dict[str, Any] | None,
                 planning: dict[str, Any] | None, unfinished: list[dict[str, Any]],
                 last_error: str | None, d_safe_m: float,
                 safety: dict[str, Any] | None = None, state_seq: int | None = None,
                 **extra: Any) -> StatusPayload:
    """The status; ``extra``: the optional fields of ``StatusPayload`` (pause_id, commands,
    recovery, loop_lag_max_ms, ...) given when known."""
    snap = snapshot or {}
    vs = vehicles_of(snap)
    vehicles = {vid: vehicle_summary(vs[vid]) if vid in vs else
                VehicleStatus(state="not_connected", connected=False) for vid in vehicle_ids}
    for vid, v in vs.items():
        vehicles.setdefault(vid, vehicle_summary(v))
    return StatusPayload(
        fleet_id=fleet_id,
        daemon_zid=zid,
        seq=seq,
        t_unix=time.time(),
        state=state,
        state_seq=state_seq,
        state_since_unix=since_unix,
        reason=reason,
        aborting=aborting,
        fleet_phase=snap.get("phase"),
        mission_id=mission_id,
        mission_time_s=_num(snap.get("mission_time_s")),
        clock_rate=_num(snap.get("clock_rate")),
        min_separation_m=separation_now_m(vs),
        min_separation_seen_m=_num(snap.get("min_separation_m")),
        d_safe_m=d_safe_m,
        safety=safety,
        vehicles=vehicles,
        plan=plan,
        planning=planning,
        unfinished=unfinished,
        last_error=last_error,
        **extra,
    )


def status_payload(**kw: Any) -> dict[str, Any]:
    """``build_status`` as its JSON object."""
    return build_status(**kw).wire()


def build_progress(state: str, snapshot: dict[str, Any] | None,
                   plan_captures: dict[str, int], planning: dict[str, Any] | None
                   ) -> ProgressPayload:
    vs = vehicles_of(snapshot)
    per: dict[str, VehicleCaptures] = {}
    for vid in sorted(set(plan_captures) | set(vs)):
        v = vs.get(vid, {})
        done = v.get("captures_done")
        planned = v.get("captures_planned", plan_captures.get(vid, 0))
        per[vid] = VehicleCaptures(done=int(done or 0), planned=int(planned or 0))
    return ProgressPayload(
        t_unix=time.time(),
        state=state,
        captures=CaptureProgress(done=sum(p.done for p in per.values()),
                                 planned=sum(p.planned for p in per.values()), vehicles=per),
        planning=planning,
    )


def progress_payload(state: str, snapshot: dict[str, Any] | None,
                     plan_captures: dict[str, int], planning: dict[str, Any] | None
                     ) -> dict[str, Any]:
    """``build_progress`` as its JSON object."""
    return build_progress(state, snapshot, plan_captures, planning).wire()


def build_event(seq: int, kind: str, message: str, *, state: str,
                vehicle_id: str | None = None, data: dict[str, Any] | None = None,
                mission_time_s: float | None = None, level: Level = "info",
                state_seq: int | None = None) -> EventPayload:
    """``state_seq``: the number of ``state`` (daemon.wire.models, Ordering)."""
    return EventPayload(seq=seq, t_unix=time.time(), kind=kind, level=level, message=message,
                        vehicle_id=vehicle_id, state=state, state_seq=state_seq,
                        mission_time_s=_num(mission_time_s), data=data or {})


def event_payload(seq: int, kind: str, message: str, *, state: str,
                  vehicle_id: str | None = None, data: dict[str, Any] | None = None,
                  mission_time_s: float | None = None, level: Level = "info",
                  state_seq: int | None = None) -> dict[str, Any]:
    """``build_event`` as its JSON object."""
    return build_event(seq, kind, message, state=state, vehicle_id=vehicle_id, data=data,
                       mission_time_s=mission_time_s, level=level, state_seq=state_seq).wire()
