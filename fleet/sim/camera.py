"""The simulated camera (MAVLink component 100) and gimbal (manager on the autopilot, device 154).

Camera protocol (MAVLink camera v2, what MAVSDK's Camera plugin asks for): HEARTBEAT of
MAV_TYPE_CAMERA at 1 Hz from component 100; REQUEST_MESSAGE for CAMERA_INFORMATION (259),
CAMERA_SETTINGS (260), STORAGE_INFORMATION (261), CAMERA_CAPTURE_STATUS (262),
CAMERA_IMAGE_CAPTURED (263, re-sent by index); the legacy request commands 521/522/525/527;
IMAGE_START_CAPTURE (2000) / IMAGE_STOP_CAPTURE (2001), single shots and intervals. Each image is
answered with CAMERA_IMAGE_CAPTURED carrying the pose at that instant: the vehicle's estimated
position and the camera's attitude quaternion (vehicle heading + gimbal yaw, gimbal pitch, no
roll: the gimbal is stabilised).

Gimbal protocol v2: the autopilot (component 1) is the gimbal manager of a MAVLink gimbal device
(component 154, MAV_TYPE_GIMBAL heartbeat): GIMBAL_MANAGER_INFORMATION on request,
GIMBAL_MANAGER_STATUS 5 Hz, GIMBAL_DEVICE_ATTITUDE_STATUS 10 Hz from the device; set with
DO_GIMBAL_MANAGER_PITCHYAW (1000) or DO_GIMBAL_MANAGER_CONFIGURE (1001), or the
GIMBAL_MANAGER_SET_PITCHYAW message. The gimbal slews at 90 deg/s.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from fleet.sim.autopilot import Autopilot
from fleet.sim.dynamics import quaternion_from_euler
from fleet.sim.link import UdpLink, mavlink2
from fleet.sim.px4 import RESULT_ACCEPTED, RESULT_DENIED, RESULT_UNSUPPORTED
from fleet.sim.telemetry import Geo, Telemetry


def _int(x: float, default: int = 0) -> int:
    return int(x) if math.isfinite(x) else default

log = logging.getLogger(__name__)

CAMERA_COMPONENT_ID = 100
GIMBAL_COMPONENT_ID = 154
PITCH_MIN_RAD = math.radians(-90.0)
PITCH_MAX_RAD = math.radians(30.0)
SLEW_RPS = math.radians(90.0)
_GIMBAL_CMDS = (mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW,
                mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE)
_CAP_FLAGS = mavlink2.CAMERA_CAP_FLAGS_CAPTURE_IMAGE
# GIMBAL_MANAGER_CAP_FLAGS: pitch axis + follow + lock, yaw axis + follow + lock, neutral
_GM_CAP = 2 | 32 | 64 | 128 | 256 | 512 | 1024
_GD_CAP = _GM_CAP  # GIMBAL_DEVICE_CAP_FLAGS use the same bit values


@dataclass(frozen=True)
class Capture:
    index: int
    t_s: float
    time_utc_us: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    relative_alt_m: float
    q: tuple[float, float, float, float]
    gimbal_pitch_rad: float
    yaw_rad: float


class SimCamera:
    def __init__(self, ap: Autopilot, geo: Geo, telemetry: Telemetry, link: UdpLink,
                 utc_clock: Callable[[], float] = time.time) -> None:
        self.ap = ap
        self.geo = geo
        self.tel = telemetry
        self.link = link
        self.utc_clock = utc_clock
        self.enc = link.encoder(CAMERA_COMPONENT_ID)
        self.gimbal_enc = link.encoder(GIMBAL_COMPONENT_ID)
        self.captures: list[Capture] = []
        self.gimbal_pitch_rad = 0.0
        self.gimbal_yaw_rad = 0.0  # relative to the vehicle heading
        self._pitch_sp = 0.0
        self._yaw_sp = 0.0
        self._yaw_lock = False
        self._last_t = 0.0
        self._next = {"hb": 0.0, "gm_status": 0.0, "gd_att": 0.0}
        self._interval_s = 0.0
        self._interval_left = 0
        self._next_shot_t = math.inf
        self._control = (0, 0)

    @property
    def image_index(self) -> int:
        return len(self.captures)

    # ------------------------------------------------------------------ periodic
    def tick(self) -> None:
        t = self.ap.t
        dt = max(0.0, t - self._last_t)
        self._last_t = t
        step = SLEW_RPS * dt
        self.gimbal_pitch_rad += max(-step, min(step, self._pitch_sp - self.gimbal_pitch_rad))
        self.gimbal_yaw_rad += max(-step, min(step, self._yaw_sp - self.gimbal_yaw_rad))
        if t >= self._next["hb"]:
            self._next["hb"] = t + 1.0
            self.link.send(self.enc.heartbeat_encode(mavlink2.MAV_TYPE_CAMERA,
                                                     mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                     mavlink2.MAV_STATE_ACTIVE, 3),
                           CAMERA_COMPONENT_ID)
            self.link.send(self.gimbal_enc.heartbeat_encode(mavlink2.MAV_TYPE_GIMBAL,
                                                            mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                                            mavlink2.MAV_STATE_ACTIVE, 3),
                           GIMBAL_COMPONENT_ID)
        if t >= self._next["gm_status"]:
            self._next["gm_status"] = t + 0.2
            self.link.send(self.tel.enc.gimbal_manager_status_encode(
                self.tel.time_boot_ms, 0, GIMBAL_COMPONENT_ID, *self._control, 0, 0), 1)
        if t >= self._next["gd_att"]:
            self._next["gd_att"] = t + 0.1
            self.link.send(self._device_attitude(), GIMBAL_COMPONENT_ID)
        if t >= self._next_shot_t:
            self._shoot()
            self._interval_left -= 1
            self._next_shot_t = (t + self._interval_s
                                 if self._interval_left != 0 and self._interval_s > 0 else math.inf)

    def _device_attitude(self) -> Any:
        flags = (mavlink2.GIMBAL_DEVICE_FLAGS_ROLL_LOCK | mavlink2.GIMBAL_DEVICE_FLAGS_PITCH_LOCK
                 | (mavlink2.GIMBAL_DEVICE_FLAGS_YAW_LOCK if self._yaw_lock else 0)
                 | mavlink2.GIMBAL_DEVICE_FLAGS_YAW_IN_VEHICLE_FRAME)
        q = quaternion_from_euler(0.0, self.gimbal_pitch_rad, self.gimbal_yaw_rad)
        return self.gimbal_enc.gimbal_device_attitude_status_encode(
            0, 0, self.tel.time_boot_ms, flags, q, 0.0, 0.0, 0.0, 0, 0.0, 0.0, 0)

    # ------------------------------------------------------------------ gimbal (on comp 1)
    def is_gimbal_command(self, cmd: int) -> bool:
        return cmd in _GIMBAL_CMDS

    def gimbal_command(self, cmd: int, p: list[float]) -> int:
        if cmd == mavlink2.MAV_CMD_DO_GIMBAL_MANAGER_CONFIGURE:
            self._control = (max(0, _int(p[0])), max(0, _int(p[1])))
            return RESULT_ACCEPTED
        pitch_deg, yaw_deg, flags = p[0], p[1], _int(p[4])
        return self._set_pitch_yaw(pitch_deg, yaw_deg, flags)

    def _set_pitch_yaw(self, pitch_deg: float, yaw_deg: float, flags: int) -> int:
        if not math.isnan(pitch_deg):
            pitch = math.radians(pitch_deg)
            if not PITCH_MIN_RAD - 1e-6 <= pitch <= PITCH_MAX_RAD + 1e-6:
                return RESULT_DENIED
            self._pitch_sp = pitch
        if not math.isnan(yaw_deg):
            self._yaw_sp = math.radians(yaw_deg)
            self._yaw_lock = bool(flags & mavlink2.GIMBAL_MANAGER_FLAGS_YAW_LOCK)
        log.debug("gimbal set pitch %.1f yaw %.1f", pitch_deg, yaw_deg)
        return RESULT_ACCEPTED

    def answers_autopilot_request(self, msg_id: int) -> bool:
        """REQUEST_MESSAGE to the autopilot: the gimbal manager's information."""
        if msg_id == 280:
            self.link.send(self.tel.enc.gimbal_manager_information_encode(
                self.tel.time_boot_ms, _GM_CAP, GIMBAL_COMPONENT_ID, 0.0, 0.0, PITCH_MIN_RAD,
                PITCH_MAX_RAD, -math.pi, math.pi), 1)
            return True
        if msg_id == 281:
            self.link.send(self.tel.enc.gimbal_manager_status_encode(
                self.tel.time_boot_ms, 0, GIMBAL_COMPONENT_ID, *self._control, 0, 0), 1)
            return True
        return False

    def handle_gimbal_device(self, msg: Any) -> bool:
        """A message for the gimbal device (component 154): information requests only."""
        if msg.get_type() not in ("COMMAND_LONG", "COMMAND_INT"):
            return False
        result = RESULT_UNSUPPORTED
        if msg.command == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            result = RESULT_DENIED
            if _int(msg.param1) == 283:
                self.link.send(self.gimbal_enc.gimbal_device_information_encode(
                    self.tel.time_boot_ms, b"reconfleet", b"SimGimbal", b"", 1, 1, 0,
                    _GD_CAP, 0, 0.0, 0.0, PITCH_MIN_RAD, PITCH_MAX_RAD, -math.pi, math.pi, 0),
                    GIMBAL_COMPONENT_ID)
                result = RESULT_ACCEPTED
        self.link.send(self.gimbal_enc.command_ack_encode(msg.command, result, 0, 0,
                                                          msg.get_srcSystem(),
                                                          msg.get_srcComponent()),
                       GIMBAL_COMPONENT_ID)
        return True

    # ------------------------------------------------------------------ camera (comp 100)
    def handle(self, msg: Any) -> bool:
        """A message for component 100; returns True when handled."""
        kind = msg.get_type()
        if kind in ("COMMAND_LONG", "COMMAND_INT"):
            p = [msg.param1, msg.param2, msg.param3, msg.param4]
            try:
                result = self._command(msg.command, p)
            except (ValueError, TypeError, OverflowError) as err:
                log.warning("camera: cannot handle command %d: %s", msg.command, err)
                result = RESULT_DENIED
            self.link.send(self.enc.command_ack_encode(msg.command, result, 0, 0,
                                                       msg.get_srcSystem(),
                                                       msg.get_srcComponent()),
                           CAMERA_COMPONENT_ID)
            return True
        return False

    def _command(self, cmd: int, p: list[float]) -> int:
        if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE:
            return self._request(_int(p[0]), p[1])
        legacy = {521: 259, 522: 260, 525: 261, 527: 262}
        if cmd in legacy:
            return self._request(legacy[cmd], 0.0)
        if cmd == mavlink2.MAV_CMD_IMAGE_START_CAPTURE:
            interval, count = p[1], _int(p[2])
            self._interval_s = max(interval, 0.0)
            self._interval_left = count if count > 0 else -1
            if count == 0 and interval <= 0:
                return RESULT_DENIED
            self._next_shot_t = self.ap.t  # at the next tick, right after the ACK
            return RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_IMAGE_STOP_CAPTURE:
            self._next_shot_t = math.inf
            self._interval_left = 0
            return RESULT_ACCEPTED
        if cmd == mavlink2.MAV_CMD_SET_CAMERA_MODE:
            return RESULT_ACCEPTED if _int(p[1]) == 0 else RESULT_DENIED
        return RESULT_UNSUPPORTED

    def _request(self, msg_id: int, p2: float) -> int:
        tb = self.tel.time_boot_ms
        e = self.enc
        out: Any = None
        if msg_id == 259:
            vendor = list(b"reconfleet".ljust(32, b"\0"))
            model = list(b"SimCam 20MP".ljust(32, b"\0"))
            out = e.camera_information_encode(tb, vendor, model, 1, 8.8, 13.2, 8.8, 5472, 3648,
                                              0, _CAP_FLAGS, 0, b"", GIMBAL_COMPONENT_ID)
        elif msg_id == 260:
            out = e.camera_settings_encode(tb, mavlink2.CAMERA_MODE_IMAGE, 0.0, 0.0)
        elif msg_id == 261:
            out = e.storage_information_encode(tb, 1, 1, mavlink2.STORAGE_STATUS_READY, 65536.0,
                                               float(len(self.captures)) * 8, 65536.0, 90.0, 60.0,
                                               mavlink2.STORAGE_TYPE_SD)
        elif msg_id == 262:
            busy = 3 if self._interval_left != 0 and self._interval_s > 0 else 0
            out = e.camera_capture_status_encode(tb, busy, 0, self._interval_s, 0, 65536.0,
                                                 len(self.captures))
        elif msg_id == 263:
            idx = _int(p2, -1)
            if not 0 <= idx < len(self.captures):
                return RESULT_DENIED
            out = self._captured_msg(self.captures[idx])
        else:
            return RESULT_DENIED
        self.link.send(out, CAMERA_COMPONENT_ID)
        return RESULT_ACCEPTED

    def _shoot(self) -> None:
        ap = self.ap
        lla = self.geo.lla_uncached(ap.pos_est_ned())
        yaw = ap.body.state.yaw_rad
        cam_yaw = yaw + self.gimbal_yaw_rad
        q = quaternion_from_euler(0.0, self.gimbal_pitch_rad, cam_yaw)
        cap = Capture(index=len(self.captures), t_s=ap.t,
                      time_utc_us=int(self.utc_clock() * 1e6), lat_deg=float(lla[0]),
                      lon_deg=float(lla[1]), alt_m=float(lla[2]),
                      relative_alt_m=float(lla[2] - self.tel.home_lla[2]),
                      q=(q[0], q[1], q[2], q[3]), gimbal_pitch_rad=self.gimbal_pitch_rad,
                      yaw_rad=yaw)
        self.captures.append(cap)
        self.link.send(self._captured_msg(cap), CAMERA_COMPONENT_ID)
        self.link.send(self.enc.camera_capture_status_encode(
            self.tel.time_boot_ms, 0, 0, self._interval_s, 0, 65536.0, len(self.captures)),
            CAMERA_COMPONENT_ID)

    def _captured_msg(self, c: Capture) -> Any:
        url = f"sim://{self.link.system_id}/IMG_{c.index:05d}.jpg".encode()
        return self.enc.camera_image_captured_encode(
            int(c.t_s * 1000), c.time_utc_us, 0, round(c.lat_deg * 1e7),
            round(c.lon_deg * 1e7), round(c.alt_m * 1000),
            round(c.relative_alt_m * 1000), list(c.q), c.index, 1, url)
