"""Setpoints of PX4's automatic modes (navigator): land, return, the no-RC position fallback.

Pure functions of the vehicle state; NED metres, the ground at z = 0.
"""

from __future__ import annotations

import math

import numpy as np

from fleet.sim.dynamics import Setpoint

LAND_ALT1_M = 10.0  # PX4 MPC_LAND_ALT1: above it, descend at MPC_Z_VEL_MAX_DN
LAND_ALT2_M = 5.0  # PX4 MPC_LAND_ALT2: below it, descend at MPC_LAND_SPEED
RTL_ARRIVED_M = 1.0


def land_descent_rate(alt_m: float, fast_mps: float, slow_mps: float) -> float:
    """PX4's landing speed profile: fast high up, MPC_LAND_SPEED near the ground."""
    frac = min(max((alt_m - LAND_ALT2_M) / (LAND_ALT1_M - LAND_ALT2_M), 0.0), 1.0)
    return slow_mps + frac * (fast_mps - slow_mps)


def land_setpoint(pos_ned: np.ndarray, hold_ned: np.ndarray, yaw_rad: float, fast_mps: float,
                  slow_mps: float, has_position: bool) -> Setpoint:
    """Descend at the landing rate over ``hold_ned`` (without a position: just descend)."""
    vz = land_descent_rate(-float(pos_ned[2]), fast_mps, slow_mps)
    if not has_position:
        return Setpoint(vel_ned=np.array([0.0, 0.0, vz]), yaw_rad=yaw_rad)
    return Setpoint(pos_ned=np.array([hold_ned[0], hold_ned[1], math.nan]),
                    vel_ned=np.array([0.0, 0.0, vz]), yaw_rad=yaw_rad)


def rtl_setpoint(pos_ned: np.ndarray, phase: str, hold_ned: np.ndarray, home_ned: np.ndarray,
                 return_alt_m: float, yaw_rad: float) -> tuple[Setpoint, str]:
    """Return to launch: "climb" to max(RTL_RETURN_ALT, current), "return" home, then "land".

    Returns the setpoint and the (possibly advanced) phase; the landing phase itself is
    ``land_setpoint`` over home.
    """
    ret_z = -max(return_alt_m, -float(hold_ned[2]))
    if phase == "climb":
        if pos_ned[2] <= ret_z + 0.5:
            phase = "return"
        return Setpoint(pos_ned=np.array([hold_ned[0], hold_ned[1], ret_z]),
                        yaw_rad=yaw_rad), phase
    if math.hypot(pos_ned[0] - home_ned[0], pos_ned[1] - home_ned[1]) < RTL_ARRIVED_M:
        phase = "land"
    return Setpoint(pos_ned=np.array([home_ned[0], home_ned[1], ret_z]), yaw_rad=yaw_rad), phase


def position_fallback_setpoint(land_speed_mps: float, yaw_rad: float) -> Setpoint:
    """PX4's "Position" failsafe with no RC, as recorded on SIH: sink at MPC_LAND_SPEED."""
    return Setpoint(vel_ned=np.array([0.0, 0.0, land_speed_mps]), yaw_rad=yaw_rad)
