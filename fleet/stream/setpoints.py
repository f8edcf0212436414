"""Trajectories -> timed offboard setpoints, every vehicle from one mission clock.

For a clock state (tau, rate, rate_dot) and a trajectory p(tau) in the plan ENU frame:

    pos = p(tau),  vel = p'(tau) * rate,  acc = p''(tau) * rate^2 + p'(tau) * rate_dot
    yaw = yaw(tau) (heading, radians clockwise from north)

``tau`` is clamped to [0, duration]: before the start and after the end the setpoint is the end
point at rest. Positions go into each vehicle's own local NED frame through
``planner.frames.VehicleFrame`` (the vehicle's GPS global origin); the free vectors only swap axes
there. MAVSDK's offboard types take the yaw in degrees (``PositionNedYaw.yaw_deg``), so a setpoint
carries ``yaw_deg`` as well as ``yaw_rad``.

Drag feed-forward: PX4's position controller maps the acceleration setpoint to thrust with no drag
model, so a vehicle with linear drag ``k`` (1/s: drag force / mass per m/s) falls behind by about
``k v / MPC_XY_VEL_P_ACC`` in velocity until the slow velocity integrator catches up. Measured on
PX4 SIH (``SIH_KDV`` 1.0 N s/m, ``SIH_MASS`` 1.0 kg): 0.55 s of lag, 1.2 m tracking RMS at 2.5 m/s.
Also, PX4's velocity loop subtracts ``MPC_XY_VEL_D_ACC * dv/dt`` (0.2), i.e. ``D a`` while
tracking: the horizontal acceleration is scaled by ``acc_xy_gain = 1 + D``. The commanded
acceleration (``acc_ned``) is therefore ``g_xy a + drag_per_s * v``; ``acc_enu`` stays the
trajectory's own. With both, PX4 SIH tracks the synthetic plan at 0.50 m RMS instead of 1.17 m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from fleet.stream.clock import ClockState
from fleet.stream.fast_eval import QuinticKinematics
from fleet.stream.send_gate import SendGate
from fleet.stream.setpoint_correction import TrackingCorrection
from planner.arrays import FloatArray
from planner.frames import VehicleFrame


class Trajectory(Protocol):
    """The one trajectory interface (planner.traj.trajectory.PiecewiseQuintic provides it)."""

    @property
    def duration_s(self) -> float: ...

    def position(self, t_s: float) -> FloatArray: ...

    def positions(self, t_s: FloatArray) -> FloatArray:
        """t_s (n,) seconds -> (n, 3) metres plan ENU: ``position`` at each time, in one call."""
        ...

    def derivative(self, t_s: float, order: int) -> FloatArray: ...

    def yaw(self, t_s: float, order: int = 0) -> float | FloatArray: ...


@dataclass(frozen=True)
class Setpoint:
    """One offboard setpoint. ``*_enu`` in the plan frame, ``*_ned`` in the vehicle's frame."""

    vehicle_id: str
    tau_s: float
    pos_enu: FloatArray  # (3,) metres
    vel_enu: FloatArray  # (3,) m/s
    acc_enu: FloatArray  # (3,) m/s^2
    pos_ned: FloatArray  # (3,) metres, vehicle local NED
    vel_ned: FloatArray  # (3,) m/s
    acc_ned: FloatArray  # (3,) m/s^2, commanded: acc_enu + drag feed-forward, vehicle NED
    yaw_rad: float
    yaw_rate_rad_s: float

    @property
    def yaw_deg(self) -> float:
        return math.degrees(self.yaw_rad)


def _vec3(x: object, name: str) -> FloatArray:
    arr = np.asarray(x, dtype=np.float64).reshape(-1)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected a (3,) vector, got shape {arr.shape}")
    return arr


def kinematics_at(traj: Trajectory, state: ClockState
                  ) -> tuple[FloatArray, FloatArray, FloatArray, float, float]:
    """(pos, vel, acc, yaw_rad, yaw_rate) of ``traj`` under the clock's time scaling, plan ENU."""
    duration = float(traj.duration_s)
    tau = min(max(state.tau_s, 0.0), duration)
    pos = _vec3(traj.position(tau), "position")
    moving = 0.0 < state.tau_s < duration
    if not moving:
        zero = np.zeros(3)
        return pos, zero, zero.copy(), float(np.asarray(traj.yaw(tau, 0))), 0.0
    d1 = _vec3(traj.derivative(tau, 1), "derivative 1")
    d2 = _vec3(traj.derivative(tau, 2), "derivative 2")
    vel = d1 * state.rate
    acc = d2 * state.rate * state.rate + d1 * state.rate_dot
    yaw = float(np.asarray(traj.yaw(tau, 0)))
    yaw_rate = float(np.asarray(traj.yaw(tau, 1))) * state.rate
    return pos, vel, acc, yaw, yaw_rate


#: the attributes ``SetpointGenerator.inputs`` is made of: setting one bumps the generator's gate
_INPUT_ATTRS = frozenset({"_traj_fast", "lead_s", "acc_xy_gain", "drag_per_s", "frame"})


class SetpointGenerator:
    """Setpoints for one vehicle: its trajectory and its frame. ``gate``
    (fleet.stream.send_gate; set by the run streaming it, None otherwise) is bumped after every
    change of ``inputs``."""

    gate: SendGate | None = None

    def __setattr__(self, name: str, value: object) -> None:
        object.__setattr__(self, name, value)
        if name in _INPUT_ATTRS:
            gate = self.gate
            if gate is not None:
                gate.bump()

    def __init__(self, vehicle_id: str, trajectory: Trajectory, frame: VehicleFrame,
                 drag_per_s: float = 0.0, lead_s: float = 0.0) -> None:
        self.vehicle_id = vehicle_id
        self.trajectory = trajectory
        self.frame = frame
        self.drag_per_s = drag_per_s  # linear drag / mass (1/s), see the module docstring
        self.lead_s = lead_s  # the setpoint is the trajectory this far ahead (s of path time)
        self.acc_xy_gain = 1.0  # horizontal acceleration feed-forward scale (see the docstring)
        # the plan's outer loop (fleet.stream.setpoint_correction): added to ``at``'s
        # position only; set and updated by fleet.mission.tracking_correction
        self.correction: TrackingCorrection | None = None

    @property
    def trajectory(self) -> Trajectory:
        return self._trajectory

    @trajectory.setter
    def trajectory(self, traj: Trajectory) -> None:
        """A new trajectory (a re-plan, the next sortie): its precomputed twin with it."""
        # the reference ``kinematics_at`` with precomputed coefficients (fleet.stream.fast_eval);
        # one tuple assigned at once, as the setpoint thread may read it meanwhile
        self._traj_fast = (traj, QuinticKinematics(traj) if QuinticKinematics.supports(traj)
                           else None)

    @property
    def _trajectory(self) -> Trajectory:
        return self._traj_fast[0]

    @property
    def inputs(self) -> tuple[object, ...]:
        """What ``at`` computes from besides the clock state (the trajectory and its fast twin,
        lead, feed-forward gains, frame): a new tuple whose items are replaced, never mutated,
        when any of them changes, so a setpoint computed earlier is still valid while they are
        the same objects (fleet.mission.setpoint_round)."""
        return (self._traj_fast, self.lead_s, self.acc_xy_gain, self.drag_per_s, self.frame)

    def at(self, state: ClockState) -> Setpoint:
        if self.lead_s > 0.0:  # the trajectory taken ``lead_s`` ahead (the autopilot's lag)
            state = ClockState(state.t_s, state.tau_s + state.rate * self.lead_s, state.rate,
                               state.rate_dot)
        traj, fast = self._traj_fast
        pos, vel, acc, yaw, yaw_rate = (kinematics_at(traj, state) if fast is None
                                        else fast.at(state))
        corr = self.correction
        if corr is not None:
            pos = pos + corr.offset_enu  # one whole (3,) array, replaced and never mutated
        return self.make(state.tau_s, pos, vel, acc, yaw, yaw_rate)

    def make(self, tau_s: float, pos_enu: FloatArray, vel_enu: FloatArray, acc_enu: FloatArray,
             yaw_rad: float, yaw_rate_rad_s: float = 0.0) -> Setpoint:
        """A setpoint from plan-frame kinematics; ``acc_ned`` gets the feed-forward model."""
        g = self.acc_xy_gain
        a_cmd = acc_enu if g == 1.0 else np.array([acc_enu[0] * g, acc_enu[1] * g, acc_enu[2]])
        return Setpoint(
            vehicle_id=self.vehicle_id, tau_s=tau_s,
            pos_enu=pos_enu, vel_enu=vel_enu, acc_enu=acc_enu,
            pos_ned=self.frame.plan_enu_to_ned(pos_enu),
            vel_ned=self.frame.vector_enu_to_ned(vel_enu),
            acc_ned=self.frame.vector_enu_to_ned(a_cmd + self.drag_per_s * vel_enu),
            yaw_rad=yaw_rad, yaw_rate_rad_s=yaw_rate_rad_s)

    def hold_at(self, pos_enu: object, yaw_rad: float, tau_s: float = 0.0) -> Setpoint:
        """A setpoint at rest at ``pos_enu`` (plan ENU)."""
        p = _vec3(pos_enu, "pos_enu")
        return self.make(tau_s, p, np.zeros(3), np.zeros(3), yaw_rad)


class FleetSetpoints:
    """All vehicles' generators, evaluated from one clock state."""

    def __init__(self, generators: dict[str, SetpointGenerator]) -> None:
        self.generators = generators

    def at(self, state: ClockState) -> dict[str, Setpoint]:
        return {vid: g.at(state) for vid, g in self.generators.items()}


def _legs_profile(u: float) -> tuple[float, float, float]:
    """Rest-to-rest minimum-jerk profile s(u) = 10u^3 - 15u^4 + 6u^5 and its u-derivatives."""
    u = min(max(u, 0.0), 1.0)
    s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
    ds = 30.0 * u * u * (1.0 - u) ** 2
    dds = 60.0 * u * (1.0 - u) * (1.0 - 2.0 * u)
    return s, ds, dds


class LegPath:
    """Straight legs between waypoints, each flown rest to rest with a minimum-jerk (quintic)
    profile: the return legs the fleet plans at run time (abort / return home). Implements the
    ``Trajectory`` interface; yaw is held constant.

    waypoints: (k+1, 3) metres plan ENU; durations_s: (k,) seconds per leg (> 0).
    """

    def __init__(self, waypoints: object, durations_s: list[float], yaw_rad: float) -> None:
        w = np.asarray(waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 3 or len(w) != len(durations_s) + 1:
            raise ValueError("waypoints must be (k+1, 3) for k durations")
        if any(d <= 0 for d in durations_s):
            raise ValueError("leg durations must be positive")
        self.waypoints = w
        self.durations = [float(d) for d in durations_s]
        self.t_knots = np.concatenate([[0.0], np.cumsum(self.durations)])
        self.yaw_rad = float(yaw_rad)

    @property
    def duration_s(self) -> float:
        return float(self.t_knots[-1])

    def _leg(self, t_s: float) -> tuple[int, float]:
        t = min(max(float(t_s), 0.0), self.duration_s)
        i = min(int(np.searchsorted(self.t_knots, t, side="right")) - 1, len(self.durations) - 1)
        return i, (t - self.t_knots[i]) / self.durations[i]

    def position(self, t_s: float) -> FloatArray:
        i, u = self._leg(t_s)
        s, _, _ = _legs_profile(u)
        return self.waypoints[i] + s * (self.waypoints[i + 1] - self.waypoints[i])

    def positions(self, t_s: FloatArray) -> FloatArray:
        """t_s (n,) seconds -> (n, 3) metres plan ENU: ``position`` vectorised (same steps)."""
        t = np.clip(np.asarray(t_s, dtype=np.float64).reshape(-1), 0.0, self.duration_s)
        i = np.minimum(np.searchsorted(self.t_knots, t, side="right") - 1,
                       len(self.durations) - 1)
        u = np.clip((t - self.t_knots[i]) / np.asarray(self.durations)[i], 0.0, 1.0)
        s = u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u)
        w = self.waypoints
        return w[i] + s[:, None] * (w[i + 1] - w[i])

    def derivative(self, t_s: float, order: int) -> FloatArray:
        if order == 0:
            return self.position(t_s)
        i, u = self._leg(t_s)
        d = self.waypoints[i + 1] - self.waypoints[i]
        _, ds, dds = _legs_profile(u)
        T = self.durations[i]
        if order == 1:
            return d * ds / T
        if order == 2:
            return d * dds / (T * T)
        raise ValueError("LegPath provides derivatives up to order 2")

    def yaw(self, t_s: float, order: int = 0) -> float:
        return self.yaw_rad if order == 0 else 0.0


def leg_duration_s(length_m: float, v_max_mps: float, a_max_mps2: float,
                   min_s: float = 1.0) -> float:
    """Shortest rest-to-rest minimum-jerk duration within speed and acceleration limits
    (peak speed 1.875 L / T, peak acceleration 5.774 L / T^2)."""
    return max(min_s, 1.875 * length_m / v_max_mps, math.sqrt(5.774 * length_m / a_max_mps2))
