"""Multicopter point-mass dynamics with a PX4-like cascaded position controller.

All vectors are in the vehicle's local NED frame (metres, m/s, m/s^2; z down, ground at z = 0).

Controller, as PX4's mc_pos_control:
  vel_sp = vel_ff + K_p * (pos_sp - pos)     (K_p = MPC_XY_P horizontally, MPC_Z_P vertically)
  vel_sp clamped to MPC_XY_VEL_MAX horizontally, MPC_Z_VEL_MAX_UP / _DN vertically
  acc_sp = acc_ff + K_v * (vel_sp - vel) + K_i * integral(vel_sp - vel)
  horizontal |acc_sp| <= (g - acc_z) * tan(MPC_TILTMAX_AIR)  (the tilt limit)
The achieved acceleration follows acc_sp through a first-order lag (attitude and thrust response,
SimParams.accel_tau_s) plus a disturbance (wind). By default there is no drag and no D term; a
written SIH_KDV / SIH_MASS adds linear drag ``-KDV/MASS * vel`` and MPC_XY_VEL_D_ACC subtracts
``D * dv/dt`` from the horizontal acc_sp, as PX4 SIH and PX4's velocity loop do. A NaN
component of pos_sp / vel_sp means "not controlled" on that axis, as in PX4's trajectory
setpoint.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from fleet.params import SimParams
from fleet.sim.px4 import GRAVITY_MPS2

Vec = np.ndarray


def _nan3() -> Vec:
    return np.full(3, np.nan)


@dataclass
class Setpoint:
    """A trajectory setpoint: NaN components are not controlled. NED, metres, rad."""

    pos_ned: Vec = field(default_factory=_nan3)
    vel_ned: Vec = field(default_factory=_nan3)
    acc_ned: Vec = field(default_factory=_nan3)
    yaw_rad: float = math.nan
    yaw_rate_rps: float = math.nan


@dataclass
class Limits:
    """Controller gains and limits, read from the PX4 parameters every step."""

    xy_p: float = 0.95
    z_p: float = 1.0
    vel_xy_max_mps: float = 12.0
    vel_up_max_mps: float = 3.0
    vel_down_max_mps: float = 1.5
    tilt_max_deg: float = 45.0
    speed_factor: float = 1.0  # a "slow vehicle" fault caps the velocity limits with this
    drag_per_s: float = 0.0  # SIH_KDV / SIH_MASS: linear drag per unit mass, 1/s
    vel_d_xy_s: float = 0.0  # MPC_XY_VEL_D_ACC: horizontal velocity-loop D gain, s


@dataclass
class BodyState:
    pos_ned: Vec = field(default_factory=lambda: np.zeros(3))
    vel_ned: Vec = field(default_factory=lambda: np.zeros(3))
    acc_ned: Vec = field(default_factory=lambda: np.zeros(3))
    yaw_rad: float = 0.0
    yaw_rate_rps: float = 0.0
    roll_rad: float = 0.0
    pitch_rad: float = 0.0


class Multicopter:
    """One airframe: ``step(dt, sp, limits, disturbance)`` advances the state by one fixed step."""

    def __init__(self, params: SimParams, yaw_rad: float = 0.0) -> None:
        self.params = params
        self.state = BodyState(yaw_rad=yaw_rad)
        self._vel_int = np.zeros(3)
        self.on_ground = True

    def reset_integrators(self) -> None:
        self._vel_int[:] = 0.0

    def velocity_setpoint(self, sp: Setpoint, limits: Limits, pos_est_ned: Vec) -> Vec:
        p = pos_est_ned
        vel_sp = np.where(np.isnan(sp.vel_ned), 0.0, sp.vel_ned)
        gains = np.array([limits.xy_p, limits.xy_p, limits.z_p])
        has_pos = ~np.isnan(sp.pos_ned)
        err = np.where(has_pos, sp.pos_ned - p, 0.0)
        vel_sp = vel_sp + gains * err
        # Axes with neither position nor velocity: hold velocity at zero (PX4 brakes them).
        vmax_xy = limits.vel_xy_max_mps * limits.speed_factor
        h = math.hypot(vel_sp[0], vel_sp[1])
        if h > vmax_xy > 0:
            vel_sp[:2] *= vmax_xy / h
        up = limits.vel_up_max_mps * limits.speed_factor
        dn = limits.vel_down_max_mps * limits.speed_factor
        vel_sp[2] = min(max(vel_sp[2], -up), dn)
        return vel_sp

    def step(self, dt: float, sp: Setpoint, limits: Limits, armed: bool,
             disturbance_acc_ned: Vec | None = None, est_error_ned: Vec | None = None) -> None:
        """Advance one step of ``dt`` seconds. Disarmed vehicles stay where they are.

        est_error_ned: the position estimate's error (GPS noise); the controller acts on
        truth + error, as PX4 acts on its estimate.
        """
        s = self.state
        sp_ = self.params
        if not armed:  # motors off: rests on the ground, or falls (a kill in the air)
            self.reset_integrators()
            s.acc_ned[:] = 0.0
            s.roll_rad = s.pitch_rad = 0.0
            s.yaw_rate_rps = 0.0
            if s.pos_ned[2] < -1e-3:
                s.vel_ned[2] += GRAVITY_MPS2 * dt
                s.pos_ned += s.vel_ned * dt
            if s.pos_ned[2] >= -1e-3:
                s.pos_ned[2] = min(s.pos_ned[2], 0.0)
                s.vel_ned[:] = 0.0
            self.on_ground = s.pos_ned[2] >= -1e-3
            return
        pos_est = s.pos_ned if est_error_ned is None else s.pos_ned + est_error_ned
        vel_sp = self.velocity_setpoint(sp, limits, pos_est)
        verr = vel_sp - s.vel_ned
        kp = np.array([sp_.vel_p_xy, sp_.vel_p_xy, sp_.vel_p_z])
        ki = np.array([sp_.vel_i_xy, sp_.vel_i_xy, sp_.vel_i_z])
        acc_ff = np.where(np.isnan(sp.acc_ned), 0.0, sp.acc_ned)
        acc_sp = acc_ff + kp * verr + ki * self._vel_int
        acc_sp[:2] -= limits.vel_d_xy_s * s.acc_ned[:2]  # D on dv/dt (0 unless written)
        # Vertical: thrust between 10 % and 90 %-ish of what the frame can give.
        acc_sp[2] = min(max(acc_sp[2], -0.8 * GRAVITY_MPS2), 0.7 * GRAVITY_MPS2)
        tilt = math.tan(math.radians(limits.tilt_max_deg))
        a_xy_max = (GRAVITY_MPS2 - acc_sp[2]) * tilt
        a_xy = math.hypot(acc_sp[0], acc_sp[1])
        saturated = a_xy > a_xy_max
        if saturated:
            acc_sp[:2] *= a_xy_max / a_xy
        if not saturated:  # conditional integration = anti-windup (also on large errors)
            self._vel_int += np.where(np.abs(verr) < 1.0, verr, 0.0) * dt
            np.clip(self._vel_int, -3.0, 3.0, out=self._vel_int)
        alpha = min(1.0, dt / sp_.accel_tau_s)
        s.acc_ned += alpha * (acc_sp - s.acc_ned)
        acc = s.acc_ned.copy()
        if disturbance_acc_ned is not None:
            acc += disturbance_acc_ned
        acc -= limits.drag_per_s * s.vel_ned  # 0 unless SIH_KDV is written
        s.vel_ned += acc * dt
        s.pos_ned += s.vel_ned * dt
        # Ground contact: the ground holds the vehicle up and stops it.
        if s.pos_ned[2] >= 0.0:
            s.pos_ned[2] = 0.0
            if s.vel_ned[2] > 0.0:
                s.vel_ned[2] = 0.0
            if s.acc_ned[2] >= -0.05:  # not lifting: friction holds it in place
                s.vel_ned[:2] = 0.0
            self.on_ground = True
            self._vel_int[2] = min(self._vel_int[2], 0.0)
        else:
            self.on_ground = False
        self._attitude(dt, sp)

    def _attitude(self, dt: float, sp: Setpoint) -> None:
        s = self.state
        p = self.params
        rate_max = math.radians(p.yaw_rate_max_dps)
        if not math.isnan(sp.yaw_rad):
            err = (sp.yaw_rad - s.yaw_rad + math.pi) % (2 * math.pi) - math.pi
            rate = p.yaw_p * err
            if not math.isnan(sp.yaw_rate_rps):
                rate += sp.yaw_rate_rps
        elif not math.isnan(sp.yaw_rate_rps):
            rate = sp.yaw_rate_rps
        else:
            rate = 0.0
        rate = min(max(rate, -rate_max), rate_max)
        s.yaw_rate_rps = rate
        s.yaw_rad = (s.yaw_rad + rate * dt + math.pi) % (2 * math.pi) - math.pi
        # Tilt from the specific force: thrust vector = acc - g (NED, g = +z).
        ax, ay, az = s.acc_ned
        cy, sy = math.cos(s.yaw_rad), math.sin(s.yaw_rad)
        a_fwd = cy * ax + sy * ay
        a_right = -sy * ax + cy * ay
        lift = GRAVITY_MPS2 - az
        s.pitch_rad = math.atan2(-a_fwd, lift)
        s.roll_rad = math.atan2(a_right * math.cos(s.pitch_rad), lift)


def quaternion_from_euler(roll_rad: float, pitch_rad: float, yaw_rad: float) -> list[float]:
    """(w, x, y, z) of the body-to-NED rotation (aerospace 3-2-1 Euler angles)."""
    cr, sr = math.cos(roll_rad / 2), math.sin(roll_rad / 2)
    cp, sp = math.cos(pitch_rad / 2), math.sin(pitch_rad / 2)
    cy, sy = math.cos(yaw_rad / 2), math.sin(yaw_rad / 2)
    return [cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy]
