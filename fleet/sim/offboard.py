"""Decoding offboard setpoint messages into the controller's ``Setpoint`` (local NED).

SET_POSITION_TARGET_LOCAL_NED: frames LOCAL_NED (1) and BODY_NED (8, velocities rotated by the
heading; positions ignored). SET_POSITION_TARGET_GLOBAL_INT: frames GLOBAL_INT (5, altitude
AMSL) and GLOBAL_RELATIVE_ALT_INT (6, above home); the position goes through planner.frames
into the vehicle's local NED, velocities and accelerations are NED already. type_mask bits as in
MAVLink: 0x7 position, 0x38 velocity, 0x1C0 acceleration, 0x400 yaw, 0x800 yaw rate ignored.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from fleet.sim.dynamics import Setpoint
from planner.frames import enu_vector_to_ned, geodetic_to_enu
from planner.params import GeoOrigin

FRAME_GLOBAL_INT = 5
FRAME_GLOBAL_RELATIVE_ALT_INT = 6
FRAME_LOCAL_NED = 1
FRAME_BODY_NED = 8


def _masked(msg: Any, mask: int, bits: int, names: tuple[str, str, str]) -> np.ndarray:
    if mask & bits == bits:
        return np.full(3, np.nan)
    return np.array([float(getattr(msg, n)) for n in names])


def _finish(msg: Any, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray,
            yaw_now_rad: float) -> Setpoint | None:
    if np.all(np.isnan(pos)) and np.all(np.isnan(vel)) and np.all(np.isnan(acc)):
        return None  # nothing PX4 could control
    mask = msg.type_mask
    yaw_sp = math.nan if mask & 0x400 else float(msg.yaw)
    rate_sp = math.nan if mask & 0x800 else float(msg.yaw_rate)
    if math.isnan(yaw_sp) and math.isnan(rate_sp):
        yaw_sp = yaw_now_rad
    return Setpoint(pos, vel, acc, yaw_sp, rate_sp)


def local_setpoint(msg: Any, yaw_now_rad: float) -> Setpoint | None:
    """SET_POSITION_TARGET_LOCAL_NED -> Setpoint, or None (unsupported frame, nothing set)."""
    frame = msg.coordinate_frame
    if frame not in (FRAME_LOCAL_NED, FRAME_BODY_NED):
        return None
    mask = msg.type_mask
    pos = _masked(msg, mask, 0x7, ("x", "y", "z"))
    vel = _masked(msg, mask, 0x38, ("vx", "vy", "vz"))
    acc = _masked(msg, mask, 0x1C0, ("afx", "afy", "afz"))
    if frame == FRAME_BODY_NED:
        c, s = math.cos(yaw_now_rad), math.sin(yaw_now_rad)
        vel = np.array([c * vel[0] - s * vel[1], s * vel[0] + c * vel[1], vel[2]])
        pos = np.full(3, np.nan)
    return _finish(msg, pos, vel, acc, yaw_now_rad)


def global_setpoint(msg: Any, origin: GeoOrigin, home_alt_m: float,
                    yaw_now_rad: float) -> Setpoint | None:
    """SET_POSITION_TARGET_GLOBAL_INT -> Setpoint in the local NED of ``origin``."""
    frame = msg.coordinate_frame
    if frame not in (FRAME_GLOBAL_INT, FRAME_GLOBAL_RELATIVE_ALT_INT):
        return None
    mask = msg.type_mask
    pos = np.full(3, np.nan)
    if mask & 0x7 != 0x7:
        alt = float(msg.alt) + (home_alt_m if frame == FRAME_GLOBAL_RELATIVE_ALT_INT else 0.0)
        enu = geodetic_to_enu([msg.lat_int * 1e-7, msg.lon_int * 1e-7, alt], origin)
        pos = enu_vector_to_ned(enu)  # same origin: NED is ENU with swapped axes
    vel = _masked(msg, mask, 0x38, ("vx", "vy", "vz"))
    acc = _masked(msg, mask, 0x1C0, ("afx", "afy", "afz"))
    return _finish(msg, pos, vel, acc, yaw_now_rad)
