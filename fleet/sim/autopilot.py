"""The simulated PX4 commander/navigator: arming, modes, commands, offboard rules, failsafes.

Time ``t`` is seconds since the vehicle booted (the simulator's clock). All positions are in the
vehicle's own local NED frame (origin = its home = its EKF origin, ground at z = 0).

PX4 behaviours reproduced (measured on SIH, see the exchange reference, or read from PX4's
commander/failsafe sources):
- OFFBOARD is refused (TEMPORARILY_REJECTED) while armed unless setpoints have been streaming for
  more than 1 s; while DISARMED PX4 accepts it even with no setpoints (then arming is refused
  until setpoints flow). We follow the measurement.
- Offboard loss (no setpoint for COM_OF_LOSS_T) -> COM_OBL_RC_ACT: 0/1/2 "Position" fallback,
  which without RC sinks at MPC_LAND_SPEED in POSCTL (as recorded) and returns to OFFBOARD by
  itself when setpoints resume (clear condition "when the condition clears"); 3 Return, 4 Land,
  5 Hold stay until a new mode command or disarm (PX4's "on mode change or disarm"). Values 6/7
  (terminate/disarm) are simulated as Land: the simulator never drops a vehicle.
- An operator mode switch (RC) changes the user intent: OFFBOARD is re-entered only on a new
  DO_SET_MODE.
- On disarm the mode returns to the last user-intended mode that does not prevent arming
  (PX4's UserModeIntention: TAKEOFF, LAND and RTL do not count): after an offboard flight and a
  LAND it is OFFBOARD again, disarmed, and arming is refused until setpoints flow or the mode
  changes (measured on SIH); after takeoff/land without offboard it is LOITER.
- The navigator reads MIS_TAKEOFF_ALT / RTL_* through ``NavigatorParams`` (at most one update a
  second): a takeoff altitude written < 1 s after another parameter write is not used by the
  next takeoff, which says "Using default takeoff altitude: X m" with the old X.
- Boot, takeoff and landing timing follow the profile (fleet.sim.profiles).
- Data-link loss (no GCS heartbeat for COM_DL_LOSS_T) -> NAV_DLL_ACT (1 Hold, 2 Return, 3 Land).
- GPS loss in the air -> LAND without position (descends, drifts with the wind).
- Battery: COM_LOW_BAT_ACT at BAT_CRIT_THR (1 Return, 2 Land, 3 Return), Land at emergency.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from fleet.params import SimParams
from fleet.sim import failsafes, px4
from fleet.sim import navigator as nav
from fleet.sim.battery import Battery
from fleet.sim.dynamics import Multicopter, Setpoint
from fleet.sim.environment import Environment
from fleet.sim.params import ParamStore
from fleet.sim.profiles import timing_for
from fleet.sim.px4 import Px4Mode

ACCEPTED = px4.RESULT_ACCEPTED
REJECTED = px4.RESULT_TEMPORARILY_REJECTED  # what PX4 answers for a denied arm/mode change
OFFBOARD_STREAM_MIN_S = 1.0
PREVENTS_ARMING = {Px4Mode.TAKEOFF, Px4Mode.LAND, Px4Mode.RTL, Px4Mode.MISSION}


class Autopilot:
    """Owns the airframe, battery and disturbances of one vehicle; stepped at a fixed rate."""

    def __init__(self, params: SimParams, store: ParamStore, seed: int,
                 statustext: Callable[[int, str], None]) -> None:
        self.params = params
        self.timing = timing_for(params)
        self.store = store
        self.nav_params = nav.NavigatorParams(store)
        self.body = Multicopter(params)
        self.env = Environment(params, seed, self.timing.home_alt_jitter_m)
        self.battery = Battery(params)
        self.say = statustext
        self.mode = Px4Mode.LOITER
        self.intended_mode = Px4Mode.LOITER
        self.mode_after_disarm = Px4Mode.LOITER
        self.armed = False
        self.landed = True
        self.failsafe: str | None = None  # reason of an active failsafe
        self._failsafe_clears = False  # True: leaves when the condition clears
        self.operator_override = False
        self.t = 0.0
        # offboard setpoint stream
        self.offboard_sp: Setpoint | None = None
        self._sp_last_t = -math.inf
        self._sp_stream_start_t = -math.inf
        # mode targets
        self._hold_ned = np.zeros(3)
        self._hold_yaw = 0.0
        self._takeoff_t = 0.0
        self._climb: nav.TakeoffClimb | None = None
        self._rtl_phase = "climb"
        self._ground_since: float | None = 0.0
        self._landed_at: float | None = None
        self._armed_at = 0.0
        self.home_ned = np.zeros(3)
        self.home_changed = False
        # faults and health
        self.gps_ok = True
        self.speed_factor = 1.0
        self.drift_vel_ned = np.zeros(3)
        self._drift_offset = np.zeros(3)
        self.gcs_last_t: float | None = None
        self.dll_active = False
        self.battery_level = 0  # 0 ok, 1 low, 2 critical, 3 emergency
        self.booted = False

    # ---------------------------------------------------------------- derived state
    @property
    def in_air(self) -> bool:
        return not self.landed

    @property
    def landed_state(self) -> int:
        if self.landed:
            return px4.LANDED_ON_GROUND
        if self.mode is Px4Mode.TAKEOFF:
            return px4.LANDED_TAKEOFF
        if self.mode is Px4Mode.LAND or (self.mode is Px4Mode.RTL and self._rtl_phase == "land"):
            return px4.LANDED_LANDING
        return px4.LANDED_IN_AIR

    def offboard_available(self) -> bool:
        loss_t = self.store.get("COM_OF_LOSS_T")
        return (self.offboard_sp is not None and self.t - self._sp_last_t <= loss_t
                and self._sp_last_t - self._sp_stream_start_t >= OFFBOARD_STREAM_MIN_S)

    def setpoints_fresh(self, grace_s: float = 0.0) -> bool:
        return self.t - self._sp_last_t <= self.store.get("COM_OF_LOSS_T") + grace_s

    def pos_est_ned(self) -> np.ndarray:
        return self.body.state.pos_ned + self.env.gps_error_ned()

    def health_ok(self) -> bool:
        return self.booted and self.gps_ok

    def prearm_ok(self) -> bool:
        if not self.health_ok() or self.failsafe is not None:
            return False
        if self.mode is Px4Mode.OFFBOARD and not self.setpoints_fresh():
            return False
        return self.battery_level < 2

    def system_status(self) -> int:
        if not self.booted:
            return px4.STATE_UNINIT
        if self.armed:
            return px4.STATE_CRITICAL if self.failsafe else px4.STATE_ACTIVE
        if self.mode is Px4Mode.OFFBOARD and not self.setpoints_fresh():
            return px4.STATE_UNINIT
        return px4.STATE_STANDBY

    # ---------------------------------------------------------------- inputs
    def on_setpoint(self, sp: Setpoint) -> None:
        if self.t - self._sp_last_t > self.store.get("COM_OF_LOSS_T"):
            self._sp_stream_start_t = self.t
        self._sp_last_t = self.t
        self.offboard_sp = sp
        if (self.failsafe == "offboard loss" and self._failsafe_clears
                and self.intended_mode is Px4Mode.OFFBOARD):
            self.say(px4.SEVERITY_INFO, "Failsafe cleared: offboard signal regained")
            self.failsafe = None
            self._set_mode(Px4Mode.OFFBOARD)

    def on_gcs_heartbeat(self) -> None:
        if self.dll_active:
            self.say(px4.SEVERITY_INFO, "GCS connection regained")
            self.dll_active = False
        self.gcs_last_t = self.t

    def arm(self, arm: bool, force: bool = False) -> int:
        if arm:
            if self.armed:
                return ACCEPTED
            if not force and not self.prearm_ok():
                self.say(px4.SEVERITY_CRITICAL, "Arming denied: " + self._prearm_reason())
                return REJECTED
            self.armed = True
            self._armed_at = self.t
            self.home_ned = self.pos_est_ned().copy()
            self.home_changed = True
            self.say(px4.SEVERITY_INFO, "Armed by external command")
            return ACCEPTED
        if not self.armed:
            return ACCEPTED
        if self.in_air and not force:
            self.say(px4.SEVERITY_CRITICAL, "Disarming denied: not landed")
            return REJECTED
        self._disarm("Disarmed by external command")
        return ACCEPTED

    def _prearm_reason(self) -> str:
        if not self.booted:
            return "system not ready"
        if not self.gps_ok:
            return "no valid global position"
        if self.mode is Px4Mode.OFFBOARD and not self.setpoints_fresh():
            return "offboard not available"
        if self.battery_level >= 2:
            return "low battery"
        return "failsafe active"

    def _disarm(self, why: str) -> None:
        self.armed = False
        self.failsafe = None
        self.home_ned = self.pos_est_ned().copy()
        self.home_changed = True
        self.operator_override = False
        self._set_mode(self.mode_after_disarm)
        self.intended_mode = self.mode_after_disarm
        self.say(px4.SEVERITY_INFO, why)

    def takeoff(self, alt_amsl_m: float, home_alt_m: float) -> int:
        if not self.armed:
            self.say(px4.SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return REJECTED
        self.nav_params.update(self.t)  # the navigator's loop: parameters, then commands
        rel = self.nav_params.get("MIS_TAKEOFF_ALT")
        if math.isnan(alt_amsl_m):
            self.say(px4.SEVERITY_INFO, f"Using default takeoff altitude: {rel:.1f} m")
        else:
            rel = alt_amsl_m - home_alt_m
        result = self.set_mode(Px4Mode.TAKEOFF)
        if result == ACCEPTED:
            alt = -float(self.pos_est_ned()[2])
            climb = self.timing.climb_mps or self.store.get("MPC_TKO_SPEED")
            self._climb = nav.TakeoffClimb(self.timing, 0.0 if self.landed else alt,
                                           max(rel, 1.0), climb, self.landed)
        return result

    def set_mode(self, mode: Px4Mode, by_operator: bool = False) -> int:
        """A mode request (DO_SET_MODE, a NAV command, or an RC operator)."""
        if mode is Px4Mode.OFFBOARD and self.armed and not (self.gps_ok
                                                            and self.offboard_available()):
            # PX4 refuses position-controlled Offboard without a valid position estimate
            self.say(px4.SEVERITY_CRITICAL, "Switching to Offboard is currently not available")
            return REJECTED
        if mode is Px4Mode.TAKEOFF and not self.armed:
            return REJECTED
        if mode in (Px4Mode.MISSION, Px4Mode.AUTO_READY):
            self.say(px4.SEVERITY_CRITICAL, "Mission mode not available: no mission")
            return px4.RESULT_DENIED
        self.intended_mode = mode
        if mode not in PREVENTS_ARMING:
            self.mode_after_disarm = mode
        self.failsafe = None
        self.operator_override = by_operator
        self._set_mode(mode)
        return ACCEPTED

    def _set_mode(self, mode: Px4Mode) -> None:
        s = self.body.state
        if mode is not self.mode:
            self._drift_offset = np.zeros(3)  # new targets start from where it really is
            self._hold_ned = self.pos_est_ned().copy()
            if self.landed:
                self._hold_ned[2] = 0.0
            self._hold_yaw = s.yaw_rad
            if mode is Px4Mode.TAKEOFF:
                self._takeoff_t = self.t
            if mode is Px4Mode.RTL:
                self._rtl_phase = "climb"
        self.mode = mode

    # ---------------------------------------------------------------- faults
    def set_gps(self, ok: bool) -> None:
        if ok == self.gps_ok:
            return
        self.gps_ok = ok
        if not ok:
            self.say(px4.SEVERITY_CRITICAL, "GPS lost: no valid global position")
        else:
            self.say(px4.SEVERITY_INFO, "GPS regained")

    # ---------------------------------------------------------------- the step
    def step(self, dt: float) -> None:
        self.t += dt
        if not self.booted and self.t >= self.timing.boot_s:
            self.booted = True
            self.home_ned = self.pos_est_ned().copy()  # PX4 sets home once it has a position
            self.home_changed = True
        self.nav_params.update(self.t)
        self.env.step(dt)
        if self.armed:
            failsafes.check(self)
        else:  # on the ground the level follows the charge (a swapped or recharged battery)
            self.battery_level = failsafes.battery_level(self)
        if self.mode is Px4Mode.TAKEOFF and self._climb is not None:
            self._climb.step(dt)
        sp = self._mode_setpoint()
        limits = nav.position_limits(self.store, self.mode is Px4Mode.RTL, self.speed_factor)
        err = self.env.gps_error_ned() if self.gps_ok else None
        if self.in_air and np.any(self.drift_vel_ned):
            sp = self._dragged(sp, dt)
        self.body.step(dt, sp, limits, self.armed,
                       self.env.disturbance_acc_ned() if self.in_air else None, err)
        self.battery.step(dt, self.armed, float(np.linalg.norm(self.body.state.vel_ned)))
        self._land_detector()

    def _dragged(self, sp: Setpoint, dt: float) -> Setpoint:
        """The drift fault: whatever the mode asks, the target slides at drift_vel_ned.

        The vehicle really moves (telemetry shows it) and nothing in its controller brings it
        back: a vehicle that wanders off its commanded path.
        """
        self._drift_offset += self.drift_vel_ned * dt
        pos = sp.pos_ned + self._drift_offset
        vel = np.where(np.isnan(sp.vel_ned), 0.0, sp.vel_ned) + self.drift_vel_ned
        return Setpoint(pos, vel, sp.acc_ned, sp.yaw_rad, sp.yaw_rate_rps)

    def trigger(self, reason: str, mode: Px4Mode, clears: bool) -> None:
        if self.failsafe == "gps loss" and reason != "gps loss":
            return  # nothing better to do without a position
        if self.mode is Px4Mode.LAND and self.failsafe is not None and mode is not Px4Mode.LAND:
            return
        self.failsafe = reason
        self._failsafe_clears = clears
        self.say(px4.SEVERITY_CRITICAL, f"Failsafe activated: {reason}")
        self._set_mode(mode)

    def _mode_setpoint(self) -> Setpoint:
        m = self.mode
        pos = self.pos_est_ned()
        hold = Setpoint(pos_ned=self._hold_ned.copy(), yaw_rad=self._hold_yaw)
        if not self.armed:
            return Setpoint()
        if m is Px4Mode.OFFBOARD:
            return self.offboard_sp if self.offboard_sp is not None else hold
        if m is Px4Mode.TAKEOFF:
            return self._takeoff_setpoint(pos)
        if m is Px4Mode.LAND or (m is Px4Mode.RTL and self._rtl_phase == "land"):
            return self._land_setpoint(pos)
        if m is Px4Mode.RTL:
            return self._rtl_setpoint(pos)
        if m in failsafes.OFFBOARD_LOSS_FALLBACK.values() and self.failsafe is not None:
            return nav.position_fallback_setpoint(self.store.get("MPC_LAND_SPEED"),
                                                  self._hold_yaw)
        if not self.gps_ok:
            return Setpoint(vel_ned=np.array([0.0, 0.0, 0.0]), yaw_rad=self._hold_yaw)
        if self.landed and m not in (Px4Mode.OFFBOARD,):
            return Setpoint(pos_ned=np.array([pos[0], pos[1], 0.5]), yaw_rad=self._hold_yaw)
        return hold

    def _takeoff_setpoint(self, pos: np.ndarray) -> Setpoint:
        climb = self._climb
        xy = self._hold_ned[:2]
        if climb is None:
            return Setpoint(pos_ned=self._hold_ned.copy(), yaw_rad=self._hold_yaw)
        target = -climb.target_alt_m
        if pos[2] <= target + self.timing.takeoff_done_m and not self.landed:
            self._hold_ned = np.array([xy[0], xy[1], target])
            self.mode = self.intended_mode = self.mode_after_disarm = Px4Mode.LOITER
        return climb.setpoint(xy, self._hold_yaw)

    def _land_setpoint(self, pos: np.ndarray) -> Setpoint:
        tm = self.timing
        slow = tm.land_slow_mps or self.store.get("MPC_LAND_SPEED")
        return nav.land_setpoint(pos, self._hold_ned, self._hold_yaw,
                                 self.store.get("MPC_Z_VEL_MAX_DN"), slow, self.gps_ok,
                                 tm.land_crawl_mps, tm.land_crawl_alt_m, tm.land_band_top_mps)

    def _rtl_setpoint(self, pos: np.ndarray) -> Setpoint:
        sp, phase = nav.rtl_setpoint(pos, self._rtl_phase, self._hold_ned, self.home_ned,
                                     self.nav_params.get("RTL_RETURN_ALT"), self._hold_yaw)
        if phase == "land" and self._rtl_phase != "land":
            self._hold_ned = np.array([self.home_ned[0], self.home_ned[1], pos[2]])
        self._rtl_phase = phase
        return sp

    def _land_detector(self) -> None:
        s = self.body.state
        tm = self.timing
        if self.landed:
            detect_t = tm.takeoff_detect_s
            by_timer = (detect_t is not None and self.mode is Px4Mode.TAKEOFF and self.armed
                        and self.t - self._takeoff_t >= detect_t)
            if self.armed and (s.pos_ned[2] < -0.3 or by_timer):
                self.landed = False
                self._ground_since = None
                self.say(px4.SEVERITY_INFO, "Takeoff detected")
            elif self.armed and self.t - self._armed_at > self.store.get("COM_DISARM_PRFLT") > 0:
                self._disarm("Disarmed: no takeoff")
            elif (self.armed and self._landed_at is not None
                  and self.t - self._landed_at > self.store.get("COM_DISARM_LAND")
                  + tm.disarm_extra_s):
                self._landed_at = None
                self._disarm("Disarmed by landing")
            return
        if self.mode is Px4Mode.TAKEOFF and self._climb is not None and not self._climb.lifting:
            self._ground_since = None  # spooling up after "Takeoff detected"
        elif self.body.on_ground:
            if self._ground_since is None:
                self._ground_since = self.t
            elif self.t - self._ground_since >= tm.land_detect_s:
                self.landed = True
                self._landed_at = self.t
                self._armed_at = self.t  # preflight auto-disarm restarts too
                self.say(px4.SEVERITY_INFO, "Landing detected")
        else:
            self._ground_since = None
