"""The telemetry an ``InProcessLink`` (fleet.sim.inprocess) receives from its simulated vehicle:
MAVSDK's streams with MAVSDK's value types, each at the rate of the MAVLink message the
simulator would send it in (fleet.sim.telemetry.DEFAULT_RATES_HZ), into the link's
``fleet.link.telemetry.VehicleTelemetry`` callbacks (so the link watch, the listeners and the
discrete-change waits are the MAVSDK vehicle's)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from mavsdk.plugins.telemetry import (
    Battery,
    FlightMode,
    Heading,
    Health,
    PositionNed,
    PositionVelocityNed,
    StatusText,
    StatusTextType,
    VelocityNed,
)
from mavsdk.plugins.telemetry import Position as GeoPosition

from fleet.link.report_watch import POSITION_STREAM, Report
from fleet.link.telemetry import VehicleTelemetry
from fleet.sim.inprocess_vehicle import InProcessVehicle
from fleet.sim.px4 import Px4Mode
from fleet.sim.telemetry import DEFAULT_RATES_HZ, Geo

MAVSDK_MODE = {Px4Mode.MANUAL: FlightMode.MANUAL, Px4Mode.ALTCTL: FlightMode.ALTCTL,
               Px4Mode.POSCTL: FlightMode.POSCTL, Px4Mode.AUTO_READY: FlightMode.READY,
               Px4Mode.TAKEOFF: FlightMode.TAKEOFF, Px4Mode.LOITER: FlightMode.HOLD,
               Px4Mode.MISSION: FlightMode.MISSION, Px4Mode.RTL: FlightMode.RETURN_TO_LAUNCH,
               Px4Mode.LAND: FlightMode.LAND, Px4Mode.OFFBOARD: FlightMode.OFFBOARD,
               Px4Mode.STABILIZED: FlightMode.STABILIZED}
MAV_SEVERITY_MAX = 7  # MAV_SEVERITY 0 emergency .. 7 debug; MAVSDK's StatusTextType reversed
# MAVSDK stream -> the simulator's MAVLink message it is read from
_STREAM_SOURCE = {"position": "GLOBAL_POSITION_INT", "heading": "GLOBAL_POSITION_INT",
                  "position_velocity_ned": "LOCAL_POSITION_NED", "flight_mode": "HEARTBEAT",
                  "armed": "HEARTBEAT", "health": "SYS_STATUS",
                  "in_air": "EXTENDED_SYS_STATE", "landed_state": "EXTENDED_SYS_STATE",
                  "battery": "BATTERY_STATUS", "home": "HOME_POSITION"}


class LazyGeoPosition(GeoPosition):
    """MAVSDK's ``Position``, its geodetic fields computed on first read: the conversion
    (pymap3d) is most of the cost of a delivery and most positions are never read as lat/lon
    (the mission reads the NED stream)."""

    def __init__(self, geo: Geo, pos_ned: np.ndarray, home_alt_m: float) -> None:
        self._geo = geo
        self._pos_ned = pos_ned.copy()
        self._home_alt_m = home_alt_m
        self._lla: np.ndarray | None = None

    def _get(self) -> np.ndarray:
        if self._lla is None:
            self._lla = self._geo.lla_uncached(self._pos_ned)
        return self._lla

    @property
    def latitude_deg(self) -> float:
        return float(self._get()[0])

    @property
    def longitude_deg(self) -> float:
        return float(self._get()[1])

    @property
    def absolute_altitude_m(self) -> float:
        return float(self._get()[2])

    @property
    def relative_altitude_m(self) -> float:
        return float(self._get()[2]) - self._home_alt_m


class TelemetryFeed:
    """The streams of one simulated vehicle into one link, on the fleet's service rounds."""

    def __init__(self, sim: InProcessVehicle, link: VehicleTelemetry) -> None:
        self.sim = sim
        self.link = link
        self._next: dict[str, float] = {}
        self._home_sent: np.ndarray | None = None
        self._cb: dict[str, Callable[[Any, Any], None]] = {
            name: link.make_callback(name) for name in (*_STREAM_SOURCE, "status_text")}

    def _due(self, msg: str, now_s: float) -> bool:
        nxt = self._next.get(msg, -math.inf)
        if now_s + 1e-9 < nxt:
            return False
        self._next[msg] = max(nxt + 1.0 / DEFAULT_RATES_HZ[msg], now_s)
        return True

    def deliver(self, now_s: float) -> None:
        """Every stream due at ``now_s`` (and a changed home), then the status texts."""
        v, ap, link = self.sim, self.sim.ap, self.link
        due = {m for m in set(_STREAM_SOURCE.values()) if self._due(m, now_s)}
        if self._home_sent is None or not np.array_equal(self._home_sent, v.home_lla):
            due.add("HOME_POSITION")  # PX4 sends HOME_POSITION at once when home changes
        cb = self._cb
        st = ap.body.state
        pos = ap.pos_est_ned()
        watch = link.report_watch
        if "HEARTBEAT" in due:
            link.last_heartbeat_s = link.heartbeat_mode_s = now_s
            watch.add_heartbeat(now_s)
            link.system_status = ap.system_status()
            link.heartbeat_main_mode = ap.mode.value[0]
            cb["flight_mode"](MAVSDK_MODE[ap.mode], None)
            cb["armed"](ap.armed, None)
        if "GLOBAL_POSITION_INT" in due and ap.gps_ok and ap.booted:
            cb["position"](LazyGeoPosition(v.geo, pos, float(v.home_lla[2])), None)
            cb["heading"](Heading(math.degrees(st.yaw_rad) % 360.0), None)
            if watch.active:
                g = v.geo.lla(pos)
                watch.add_report(POSITION_STREAM, Report(
                    now_s, ap.t, (float(g[0]), float(g[1]), float(g[2]))))
        if "LOCAL_POSITION_NED" in due and ap.gps_ok and ap.booted:
            vel = st.vel_ned
            cb["position_velocity_ned"](PositionVelocityNed(
                PositionNed(float(pos[0]), float(pos[1]), float(pos[2])),
                VelocityNed(float(vel[0]), float(vel[1]), float(vel[2]))), None)
        if "SYS_STATUS" in due:
            ok = ap.booted and ap.gps_ok
            cb["health"](Health(True, True, True, ok, ok, ap.booted, ap.prearm_ok()), None)
        if "EXTENDED_SYS_STATE" in due:
            cb["in_air"](ap.in_air, None)
            cb["landed_state"](int(ap.landed_state), None)
        if "BATTERY_STATUS" in due:
            cb["battery"](Battery(remaining_percent=float(round(ap.battery.remaining_pct))),
                          None)
        if "HOME_POSITION" in due and ap.booted:
            h = self._home_sent = v.home_lla.copy()
            cb["home"](GeoPosition(float(h[0]), float(h[1]), float(h[2]), 0.0), None)
        while v.texts:
            sev, text = v.texts.pop(0)
            cb["status_text"](StatusText(StatusTextType(MAV_SEVERITY_MAX - sev), text), None)
