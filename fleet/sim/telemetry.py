"""Telemetry streams of the simulated autopilot, at PX4 SIH's rates, and their MAVLink messages.

Rates (Hz) follow the recorded PX4 SIH streams, except ATTITUDE at 50 instead of 100 (CPU on a
shared 2-core machine): ATTITUDE / ATTITUDE_QUATERNION / GLOBAL_POSITION_INT 50,
LOCAL_POSITION_NED 30, GPS_RAW_INT 8, SYS_STATUS 5, EXTENDED_SYS_STATE 5 (1 once a ground
station sets its interval), VFR_HUD 10, HEARTBEAT 1, HOME_POSITION / BATTERY_STATUS 0.5.
SET_MESSAGE_INTERVAL changes any of them (-1 disables, 0 restores the default).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from fleet.sim import px4
from fleet.sim.autopilot import Autopilot
from fleet.sim.dynamics import quaternion_from_euler
from fleet.sim.link import mavlink2
from planner.frames import VehicleFrame, enu_to_geodetic
from planner.params import GeoOrigin

DEFAULT_RATES_HZ: dict[str, float] = {
    "HEARTBEAT": 1.0,
    "ATTITUDE": 50.0,
    "ATTITUDE_QUATERNION": 50.0,
    "GLOBAL_POSITION_INT": 50.0,
    "LOCAL_POSITION_NED": 30.0,
    "GPS_RAW_INT": 8.0,
    "SYS_STATUS": 5.0,
    "EXTENDED_SYS_STATE": 5.0,
    "VFR_HUD": 10.0,
    "HOME_POSITION": 0.5,
    "BATTERY_STATUS": 0.5,
}
MSG_IDS: dict[int, str] = {
    0: "HEARTBEAT", 30: "ATTITUDE", 31: "ATTITUDE_QUATERNION", 33: "GLOBAL_POSITION_INT",
    32: "LOCAL_POSITION_NED", 24: "GPS_RAW_INT", 1: "SYS_STATUS", 245: "EXTENDED_SYS_STATE",
    74: "VFR_HUD", 242: "HOME_POSITION", 147: "BATTERY_STATUS",
}


@dataclass
class _Stream:
    interval_s: float
    next_t: float


class Geo:
    """Local NED of one vehicle <-> geodetic, through planner.frames, cached per step."""

    def __init__(self, origin: GeoOrigin) -> None:
        self.origin = origin
        self._frame = VehicleFrame(origin, origin)
        self._key: tuple[float, float, float] | None = None
        self._lla = np.array([origin.lat, origin.lon, origin.alt])

    def lla(self, pos_ned: np.ndarray) -> np.ndarray:
        """(3,) NED metres -> (3,) lat_deg, lon_deg, alt_m (ellipsoid)."""
        key = (float(pos_ned[0]), float(pos_ned[1]), float(pos_ned[2]))
        if key != self._key:
            self._key = key
            self._lla = enu_to_geodetic(self._frame.ned_to_plan_enu(pos_ned), self.origin)
        return self._lla

    def lla_uncached(self, pos_ned: np.ndarray) -> np.ndarray:
        return enu_to_geodetic(self._frame.ned_to_plan_enu(pos_ned), self.origin)


class Telemetry:
    """Decides which streams are due and builds their messages from the autopilot's state."""

    def __init__(self, ap: Autopilot, geo: Geo, send: Callable[[mavlink2.MAVLink_message], None],
                 enc: mavlink2.MAVLink) -> None:
        self.ap = ap
        self.geo = geo
        self._send = send
        self.enc = enc
        self._streams = {n: _Stream(1.0 / hz, 0.0) for n, hz in DEFAULT_RATES_HZ.items()}
        self.home_lla = np.array([geo.origin.lat, geo.origin.lon, geo.origin.alt])

    def interval_s(self, name: str) -> float:
        """The stream ``name``'s interval now (s; inf: disabled)."""
        return self._streams[name].interval_s

    def set_interval(self, msg_id: int, interval_us: float) -> bool:
        name = MSG_IDS.get(msg_id)
        if name is None:
            return False
        s = self._streams[name]
        if interval_us < 0:
            s.interval_s = math.inf
        elif interval_us == 0:
            s.interval_s = 1.0 / DEFAULT_RATES_HZ[name]
        else:
            s.interval_s = max(interval_us * 1e-6, 0.01)
        s.next_t = self.ap.t
        return True

    def tick(self) -> None:
        t = self.ap.t
        if self.ap.home_changed:
            self.ap.home_changed = False
            self.home_lla = self.geo.lla_uncached(self.ap.home_ned)
            self._streams["HOME_POSITION"].next_t = t
        for name, s in self._streams.items():
            if t + 1e-9 >= s.next_t:
                # absolute schedule; skip missed periods after a stall instead of bursting
                s.next_t = max(s.next_t + s.interval_s, t)
                msg = self.build(name)
                if msg is not None:
                    self._send(msg)

    @property
    def time_boot_ms(self) -> int:
        return int(self.ap.t * 1000) & 0xFFFFFFFF

    def build(self, name: str) -> mavlink2.MAVLink_message | None:
        """One message of a stream (None when the autopilot has nothing valid to say)."""
        ap, enc = self.ap, self.enc
        st = ap.body.state
        pos = ap.pos_est_ned()
        if name == "HEARTBEAT":
            return enc.heartbeat_encode(mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_PX4,
                                        px4.base_mode(ap.mode, ap.armed), ap.mode.custom_mode,
                                        ap.system_status(), 3)
        if name == "ATTITUDE":
            return enc.attitude_encode(self.time_boot_ms, st.roll_rad, st.pitch_rad, st.yaw_rad,
                                       0.0, 0.0, st.yaw_rate_rps)
        if name == "ATTITUDE_QUATERNION":
            q = quaternion_from_euler(st.roll_rad, st.pitch_rad, st.yaw_rad)
            return enc.attitude_quaternion_encode(self.time_boot_ms, *q, 0.0, 0.0,
                                                  st.yaw_rate_rps)
        if name == "GLOBAL_POSITION_INT":
            if not ap.gps_ok or not ap.booted:
                return None
            lla = self.geo.lla(pos)
            v = st.vel_ned
            hdg = round(math.degrees(st.yaw_rad) % 360 * 100) % 36000
            return enc.global_position_int_encode(
                self.time_boot_ms, round(lla[0] * 1e7), round(lla[1] * 1e7),
                round(lla[2] * 1000), round((lla[2] - self.home_lla[2]) * 1000),
                round(v[0] * 100), round(v[1] * 100), round(v[2] * 100), hdg)
        if name == "LOCAL_POSITION_NED":
            if not ap.gps_ok or not ap.booted:
                return None
            v = st.vel_ned
            return enc.local_position_ned_encode(self.time_boot_ms, pos[0], pos[1], pos[2],
                                                 v[0], v[1], v[2])
        if name == "GPS_RAW_INT":
            return self._gps_raw(pos)
        if name == "SYS_STATUS":
            return self._sys_status()
        if name == "EXTENDED_SYS_STATE":
            return enc.extended_sys_state_encode(0, ap.landed_state)
        if name == "VFR_HUD":
            v = st.vel_ned
            return enc.vfr_hud_encode(math.hypot(v[0], v[1]), math.hypot(v[0], v[1]),
                                      int(math.degrees(st.yaw_rad) % 360), 47 if ap.in_air else 0,
                                      float(-pos[2] + self.geo.origin.alt), float(-v[2]))
        if name == "HOME_POSITION":
            return self.home_position()
        if name == "BATTERY_STATUS":
            b = ap.battery
            volts = [int(b.voltage_v * 1000)] + [65535] * 9
            return enc.battery_status_encode(
                0, 1, 1, 32767, volts, int(b.current_a(ap.armed) * 100), -1, -1,
                round(b.remaining_pct), 0, 1 if b.remaining_pct > 15 else 2)
        raise KeyError(name)

    def _gps_raw(self, pos: np.ndarray) -> mavlink2.MAVLink_message:
        ap, enc = self.ap, self.enc
        ok = ap.gps_ok and ap.booted
        usec = int(ap.t * 1e6)
        if not ok:
            return enc.gps_raw_int_encode(usec, 0, 0, 0, 0, 65535, 65535, 0, 65535, 0)
        lla = self.geo.lla(pos)
        v = ap.body.state.vel_ned
        cog = round(math.degrees(math.atan2(v[1], v[0])) % 360 * 100) % 36000
        alt_mm = round(lla[2] * 1000)
        return enc.gps_raw_int_encode(usec, 3, round(lla[0] * 1e7), round(lla[1] * 1e7),
                                      alt_mm, 70, 110, int(math.hypot(v[0], v[1]) * 100), cog,
                                      10, alt_mm, 900, 1780, 250, 0)

    def _sys_status(self) -> mavlink2.MAVLink_message:
        ap = self.ap
        present, enabled, health = px4.SYS_STATUS_PRESENT, px4.SYS_STATUS_ENABLED, \
            px4.SYS_STATUS_HEALTH
        if not ap.booted:
            present &= ~px4.SENSOR_GPS
            health &= ~(px4.SENSOR_XY_POSITION_CONTROL | px4.SENSOR_PREARM_CHECK)
        if not ap.gps_ok:
            health &= ~(px4.SENSOR_GPS | px4.SENSOR_XY_POSITION_CONTROL)
        if not ap.prearm_ok():
            health &= ~px4.SENSOR_PREARM_CHECK
        b = ap.battery
        return self.enc.sys_status_encode(present, enabled, health, 250, int(b.voltage_v * 1000),
                                           int(b.current_a(ap.armed) * 100),
                                           round(b.remaining_pct), 0, 0, 0, 0, 0, 0)

    def home_position(self) -> mavlink2.MAVLink_message:
        h = self.home_lla
        hn = self.ap.home_ned
        return self.enc.home_position_encode(
            round(h[0] * 1e7), round(h[1] * 1e7), round(h[2] * 1000),
            float(hn[0]), float(hn[1]), float(hn[2]), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
            int(self.ap.t * 1e6))

    def gps_global_origin(self) -> mavlink2.MAVLink_message:
        o = self.geo.origin
        return self.enc.gps_global_origin_encode(round(o.lat * 1e7), round(o.lon * 1e7),
                                                  round(o.alt * 1000), int(self.ap.t * 1e6))
