"""Camera triggering at planned capture times, and the capture manifest (photogrammetry geotags).

For each vehicle, captures are sorted by planned mission time. The gimbal is pointed
``gimbal_lead_s`` of mission time before a capture (MAVSDK Gimbal ``set_angles``: pitch, yaw
following the vehicle); the camera is triggered when mission time reaches the capture time
(MAVSDK Camera ``take_photo``). The actual pose (position, heading) is read from telemetry at the
trigger. A vehicle without a camera (``has_camera: false`` or no camera discovered) gets recorded
"virtual" captures and one warning.

A virtual camera has no shutter to wait for: with ``time_of_tau`` (the mission time -> the link's
clock, ``FlightTolerances.virtual_capture_at_planned_time``) it fires at the capture's planned
time exactly, and the pose recorded is the vehicle's at that time, interpolated between the
telemetry samples around it (``VehicleLink.pos_vel_enu_at``, fleet.link.pose_history); the
position error is that pose against the planned viewpoint, i.e. what the vehicle's tracking
left. Without it (or when the samples do not reach that time) the virtual capture fires when
the event loop gets to it, as a real camera does, and records the pose read then: on a loaded
machine the loop ran 64-69 ms (p50) and 150-190 ms (p95) after the planned time (PX4 SIH, load
16-22, normal scheduling class): 0.5-0.65 m along the path at 4 m/s (docs/benchmarks.md).

With ``closest_window_s`` (``FlightTolerances.virtual_capture_window_s``) a virtual capture
fires instead at the vehicle's closest approach to the viewpoint within that window around the
planned time, the camera's shortest interval kept (fleet.mission.capture_closest).

Manifest rows (``fleet.mission.records.CAPTURE_FIELDS``): index, vehicle, mission time, UTC time,
planned
and actual position (lat, lon, alt and plan ENU), heading, gimbal pitch, position error.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime, timedelta
from typing import Any, Protocol

import numpy as np

from fleet.link.protocol import CameraLink, VehicleLink
from fleet.mission.capture_closest import capture_window_tau, closest_capture_time
from planner.frames import enu_to_geodetic
from planner.params import GeoOrigin

log = logging.getLogger(__name__)
_BISECT_STEPS = 40  # wall_time_of: a 10 s window to ~10 ns
#: ``CameraControl`` (the MAVSDK camera) lives in fleet.link.camera; the name is kept here



class _CaptureLike(Protocol):
    t_s: float
    pos_enu: Any
    yaw_rad: float
    gimbal_pitch_rad: float


@dataclass
class _VehicleCaptures:
    captures: list[_CaptureLike]
    next_trigger: int = 0
    next_point: int = 0
    taken: int = 0
    failed: int = 0
    last_tau_s: float | None = None  # mission time of its last capture fired


@dataclass
class _CaptureScheduler:
    """Decides when to point and trigger; ``fleet.mission.fleet_mission`` runs the returned
    coroutines."""

    plan_origin: GeoOrigin
    cameras: dict[str, CameraLink]
    capture_timeout_s: float = 2.0
    gimbal_lead_s: float = 1.0
    record: Callable[[dict[str, Any]], None] | None = None
    per_vehicle: dict[str, _VehicleCaptures] = field(default_factory=dict)
    manifest: list[dict[str, Any]] = field(default_factory=list)
    errors_m: list[float] = field(default_factory=list)
    inflight: int = 0
    _index: int = 0
    #: mission time before the current sortie (fleet.mission.sorties): manifest times count from the
    #: start of the mission, capture times in the plan from the start of their sortie
    time_offset_s: float = 0.0
    #: mission time -> the link's clock (virtual captures at their planned time; None: off)
    time_of_tau: Callable[[float], float] | None = None
    #: with ``time_of_tau``: a virtual capture at the closest approach within this window of
    #: mission time around its planned time (fleet.mission.capture_closest; 0: off), keeping
    #: ``min_interval_s`` (the camera's shortest interval) to its neighbours
    closest_window_s: float = 0.0
    min_interval_s: float = 2.0
    #: waited past the window's end before the search, so a sample brackets its end (s)
    closest_settle_s: float = 0.05
    #: the manifest's rows reach ``record`` in index order: two vehicles' rows written by two
    #: worker threads could land swapped in the files (captures.json read 0, 1, 2, 3, 5, 4 on a
    #: loaded machine); asyncio's lock wakes its waiters first come, first served
    _record_lock: asyncio.Lock = field(default_factory=asyncio.Lock, repr=False)

    def set_next_index(self, index: int) -> None:
        """The manifest index of the next capture (a mission continued after a ground-station
        restart numbers on from the rows recorded: fleet.mission.sortie_resume)."""
        self._index = int(index)

    def add_vehicle(self, vehicle_id: str, captures: list[_CaptureLike]) -> None:
        self.per_vehicle[vehicle_id] = _VehicleCaptures(sorted(captures, key=lambda c: c.t_s))

    @property
    def planned(self) -> int:
        return sum(len(v.captures) for v in self.per_vehicle.values())

    @property
    def taken(self) -> int:
        return sum(v.taken for v in self.per_vehicle.values())

    def all_triggered(self) -> bool:
        return all(v.next_trigger == len(v.captures) for v in self.per_vehicle.values())

    def done(self, vehicle_id: str) -> int:
        return self.per_vehicle[vehicle_id].taken

    def due(self, tau_s: float) -> list[tuple[str, str, int]]:
        """(vehicle, "point" | "trigger", capture number) actions due at mission time tau."""
        out: list[tuple[str, str, int]] = []
        for vid, vc in self.per_vehicle.items():
            while vc.next_point < len(vc.captures) and \
                    vc.captures[vc.next_point].t_s - self.gimbal_lead_s <= tau_s:
                out.append((vid, "point", vc.next_point))
                vc.next_point += 1
            while vc.next_trigger < len(vc.captures) and \
                    vc.captures[vc.next_trigger].t_s <= tau_s:
                out.append((vid, "trigger", vc.next_trigger))
                vc.next_trigger += 1
        return out

    async def run_action(self, vehicle: VehicleLink, kind: str, k: int, tau_s: float) -> None:
        vc = self.per_vehicle[vehicle.id]
        cap = vc.captures[k]
        cam = self.cameras[vehicle.id]
        if kind == "point":
            res = await cam.point(cap.gimbal_pitch_rad, self.capture_timeout_s)
            if res not in ("ok", "virtual"):
                log.warning("%s: pointing the gimbal for capture %d: %s", vehicle.id, k, res)
            return
        self.inflight += 1
        try:
            await self._trigger(vehicle, vc, cam, k, cap, tau_s)
        finally:
            self.inflight -= 1

    async def _trigger(self, vehicle: VehicleLink, vc: _VehicleCaptures, cam: CameraLink,
                       k: int, cap: _CaptureLike, tau_s: float) -> None:
        now_utc = datetime.now(UTC)
        read_s = vehicle.now_s()
        pv_age_s = vehicle.age_s("position_velocity_ned")  # how old that sample is now
        fired_tau_s, pv = tau_s, None
        at_plan_pv: tuple[Any, Any] | None = None  # the pose at the planned time (virtual)
        if cam.virtual and self.time_of_tau is not None:
            fired_s = self.time_of_tau(cap.t_s)  # the planned time, on the link's clock
            pv = vehicle.pos_vel_enu_at(fired_s)
            at_plan_pv = pv
            closest = await self._closest(vehicle, vc, k, cap, tau_s)
            if closest is not None:
                fired_tau_s, fired_s, pv = closest
                now_utc, read_s = datetime.now(UTC), vehicle.now_s()
                now_utc -= timedelta(seconds=max(0.0, read_s - fired_s))
            elif pv is not None:
                fired_tau_s = cap.t_s
                now_utc -= timedelta(seconds=max(0.0, read_s - fired_s))
        vc.last_tau_s = fired_tau_s
        utc = now_utc.isoformat(timespec="milliseconds")
        lla = vehicle.lla()
        if pv is not None:  # the interpolated pose's own latitude / longitude / altitude
            g = enu_to_geodetic(pv[0], self.plan_origin)
            lla = (float(g[0]), float(g[1]), float(g[2]))
        else:
            pv = vehicle.pos_vel_enu()
        yaw = vehicle.yaw_rad
        ok, res = await cam.trigger(self.capture_timeout_s)
        if ok:
            vc.taken += 1
        else:
            vc.failed += 1
            log.warning("%s: capture %d at t=%.1f s failed: %s", vehicle.id, k, cap.t_s, res)
        planned = np.asarray(cap.pos_enu, dtype=np.float64)
        planned_lla = enu_to_geodetic(planned, self.plan_origin)
        actual = pv[0] if pv is not None else np.full(3, np.nan)
        err = float(np.linalg.norm(actual - planned))
        if math.isfinite(err):
            self.errors_m.append(err)
        row = {
            "index": self._index, "vehicle": vehicle.id,
            "mission_time_s": round(fired_tau_s + self.time_offset_s, 3),
            "planned_time_s": cap.t_s + self.time_offset_s, "utc_time": utc,
            "planned_lat": float(planned_lla[0]), "planned_lon": float(planned_lla[1]),
            "planned_alt_m": float(planned_lla[2]),
            "planned_e_m": float(planned[0]), "planned_n_m": float(planned[1]),
            "planned_u_m": float(planned[2]),
            "actual_lat": lla[0] if lla else None, "actual_lon": lla[1] if lla else None,
            "actual_alt_m": lla[2] if lla else None,
            "actual_e_m": float(actual[0]), "actual_n_m": float(actual[1]),
            "actual_u_m": float(actual[2]),
            "heading_deg": math.degrees(yaw) % 360.0 if math.isfinite(yaw) else None,
            "planned_heading_deg": math.degrees(cap.yaw_rad) % 360.0,
            "gimbal_pitch_deg": math.degrees(cap.gimbal_pitch_rad),
            "position_error_m": err if math.isfinite(err) else None,
            "virtual": cam.virtual, "camera_result": res,
            # diagnostics (not in the manifest files, CAPTURE_FIELDS): the telemetry sample's
            # age at the trigger and its velocity (bench/bench_fleet.py splits the error)
            "sample_age_s": pv_age_s, "read_s": read_s,
            "actual_vel_enu": pv[1].tolist() if pv is not None else None,
            # a virtual capture's error at its planned time (= position_error_m unless it
            # fired at the closest approach: closest_window_s)
            "planned_time_error_m": float(np.linalg.norm(at_plan_pv[0] - planned))
            if at_plan_pv is not None else None,
        }
        self._index += 1
        self.manifest.append(row)
        if self.record is not None:
            # the manifest is fsynced: off the event loop, so setpoint ticks stay on time; one
            # row at a time, in index order (no await between the index and the lock's queue)
            async with self._record_lock:
                await asyncio.to_thread(self.record, row)

    async def _closest(self, vehicle: VehicleLink, vc: _VehicleCaptures, k: int,
                       cap: _CaptureLike, tau_s: float
                       ) -> tuple[float, float, tuple[Any, Any]] | None:
        """(mission time, link time, pose) of the closest approach (``closest_window_s``),
        once the window has passed; None when off, empty or no pose recorded in it."""
        nxt = vc.captures[k + 1].t_s if k + 1 < len(vc.captures) else None
        window = capture_window_tau(cap.t_s, self.closest_window_s, vc.last_tau_s, nxt,
                                    self.min_interval_s)
        if window is None or self.time_of_tau is None:
            return None
        # mission time runs at most at rate 1: this long after ``tau_s`` the window has passed
        await asyncio.sleep(max(0.0, window[1] - tau_s) + self.closest_settle_s)
        target = np.asarray(cap.pos_enu, dtype=np.float64)
        return closest_capture_time(vehicle, target, window, self.time_of_tau)

    def error_p95_m(self) -> float:
        return float(np.percentile(self.errors_m, 95)) if self.errors_m else math.nan


def wall_time_of(state_at: Callable[[float], Any], tau_s: float, now_s: float,
                 window_s: float = 10.0) -> float:
    """The earliest time in the ``window_s`` before ``now_s`` at which the mission clock
    (``state_at``: ``Clock.state_at``; its mission time never decreases) reached ``tau_s``
    (bisection; ``now_s`` if not reached, the window's start if reached before it)."""
    lo, hi = now_s - window_s, now_s
    if state_at(hi).tau_s < tau_s:
        return hi
    if state_at(lo).tau_s >= tau_s:
        return lo
    for _ in range(_BISECT_STEPS):
        mid = 0.5 * (lo + hi)
        if state_at(mid).tau_s >= tau_s:
            hi = mid
        else:
            lo = mid
    return hi
