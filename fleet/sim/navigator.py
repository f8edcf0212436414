"""Setpoints of PX4's automatic modes (navigator): takeoff, land, return, the no-RC position
fallback; the navigator's copy of its parameters, refreshed at most once a second; and the
position controller's limits from its MPC_* parameters.

NED metres, the ground at z = 0. Timing comes from the profile (fleet.sim.profiles).
"""

from __future__ import annotations

import math

import numpy as np

from fleet.sim.dynamics import Limits, Setpoint
from fleet.sim.params import ParamStore
from fleet.sim.profiles import TimingProfile

LAND_ALT1_M = 10.0  # PX4 MPC_LAND_ALT1: above it, descend at MPC_Z_VEL_MAX_DN
LAND_ALT2_M = 5.0  # PX4 MPC_LAND_ALT2: below it, descend at MPC_LAND_SPEED
RTL_ARRIVED_M = 1.0
NAV_PARAM_INTERVAL_S = 1.0  # PX4 navigator: SubscriptionInterval _parameter_update_sub{..., 1_s}
NAV_PARAMS = ("MIS_TAKEOFF_ALT", "RTL_RETURN_ALT", "RTL_DESCEND_ALT")
MIN_MASS_KG = 1e-3  # a written SIH_MASS below this (0: a division by zero) counts as this


class NavigatorParams:
    """The navigator's copy of its parameters, as PX4's uORB::SubscriptionInterval (1 s) gives
    it: a change is copied when the interval since ``last`` has passed, and then
    ``last = clamp(last + interval, now - interval, now)``. After a quiet spell two changes in
    quick succession are both copied at once; a third one within the second waits for the next
    slot (the preflight's failsafe writes, then MIS_TAKEOFF_ALT: the takeoff uses the old one).
    """

    def __init__(self, store: ParamStore) -> None:
        self._store = store
        self._values = {n: store.get(n) for n in NAV_PARAMS}
        self._generation = store.generation
        self._last_t = -math.inf  # never copied (PX4: _last_update 0, long before)

    def update(self, t: float) -> None:
        interval = NAV_PARAM_INTERVAL_S
        if self._store.generation != self._generation and t - self._last_t >= interval:
            self._values = {n: self._store.get(n) for n in NAV_PARAMS}
            self._generation = self._store.generation
            self._last_t = min(max(self._last_t + interval, t - interval), t)

    def get(self, name: str) -> float:
        return self._values[name]


class TakeoffClimb:
    """The takeoff's altitude reference: on the ground until lift-off, then a velocity ramp,
    a constant climb and (with a braking deceleration) a smooth stop at the target.

    Altitudes are metres up (positive); ``setpoint`` returns NED.
    """

    def __init__(self, prof: TimingProfile, start_alt_m: float, target_alt_m: float,
                 climb_mps: float, on_ground: bool) -> None:
        self.prof = prof
        self.target_alt_m = target_alt_m
        self.ref_alt_m = start_alt_m
        self.climb_mps = climb_mps
        self.wait_s = prof.liftoff_s if on_ground else 0.0
        self.elapsed_s = 0.0
        self.v_mps = 0.0

    def step(self, dt: float) -> None:
        self.elapsed_s += dt
        climb_t = self.elapsed_s - self.wait_s
        if climb_t < 0:
            return
        p = self.prof
        v = self.climb_mps * (min(1.0, climb_t / p.climb_ramp_s) if p.climb_ramp_s > 0 else 1.0)
        left = max(0.0, self.target_alt_m - self.ref_alt_m)
        if p.climb_brake_mps2 > 0:
            v = min(v, math.sqrt(2.0 * p.climb_brake_mps2 * left))
        self.v_mps = v if left > 0 else 0.0
        self.ref_alt_m = min(self.target_alt_m, self.ref_alt_m + self.v_mps * dt)

    @property
    def lifting(self) -> bool:
        return self.elapsed_s >= self.wait_s

    def setpoint(self, xy_ned: np.ndarray, yaw_rad: float) -> Setpoint:
        if not self.lifting:  # spooling up: keep it pressed on the ground
            return Setpoint(pos_ned=np.array([xy_ned[0], xy_ned[1], 0.5]), yaw_rad=yaw_rad)
        return Setpoint(pos_ned=np.array([xy_ned[0], xy_ned[1], -self.ref_alt_m]),
                        vel_ned=np.array([0.0, 0.0, -self.v_mps]), yaw_rad=yaw_rad)


def land_descent_rate(alt_m: float, fast_mps: float, slow_mps: float,
                      band_top_mps: float | None = None) -> float:
    """PX4's landing speed profile: ``fast_mps`` above MPC_LAND_ALT1, interpolated between
    ALT1 and ALT2 from ``band_top_mps`` (None: ``fast_mps``) down to ``slow_mps``, and
    ``slow_mps`` below ALT2."""
    if alt_m >= LAND_ALT1_M:
        return fast_mps
    top = fast_mps if band_top_mps is None else band_top_mps
    frac = min(max((alt_m - LAND_ALT2_M) / (LAND_ALT1_M - LAND_ALT2_M), 0.0), 1.0)
    return slow_mps + frac * (top - slow_mps)


def land_setpoint(pos_ned: np.ndarray, hold_ned: np.ndarray, yaw_rad: float, fast_mps: float,
                  slow_mps: float, has_position: bool, crawl_mps: float | None = None,
                  crawl_alt_m: float = 0.0, band_top_mps: float | None = None) -> Setpoint:
    """Descend at the landing rate over ``hold_ned`` (without a position: just descend);
    below ``crawl_alt_m`` at ``crawl_mps`` (PX4 MPC_LAND_CRWL with a distance sensor)."""
    alt = -float(pos_ned[2])
    vz = land_descent_rate(alt, fast_mps, slow_mps, band_top_mps)
    if crawl_mps is not None and alt < crawl_alt_m:
        vz = crawl_mps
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


def position_limits(store: ParamStore, returning: bool, speed_factor: float) -> Limits:
    """The position controller's gains and limits from PX4's MPC_* parameters; while
    ``returning`` (RTL) the horizontal speed is capped at MPC_XY_CRUISE; ``speed_factor`` is
    the ``slow`` fault's cap (1: none)."""
    lim = Limits(xy_p=store.get("MPC_XY_P"), z_p=store.get("MPC_Z_P"),
                 vel_xy_max_mps=store.get("MPC_XY_VEL_MAX"),
                 vel_up_max_mps=store.get("MPC_Z_VEL_MAX_UP"),
                 vel_down_max_mps=store.get("MPC_Z_VEL_MAX_DN"),
                 tilt_max_deg=store.get("MPC_TILTMAX_AIR"), speed_factor=speed_factor,
                 drag_per_s=store.get("SIH_KDV") / max(store.get("SIH_MASS"), MIN_MASS_KG),
                 vel_d_xy_s=store.get("MPC_XY_VEL_D_ACC"))
    if returning:
        lim.vel_xy_max_mps = min(lim.vel_xy_max_mps, store.get("MPC_XY_CRUISE"))
    return lim
