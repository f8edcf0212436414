"""Preflight: every check on every vehicle, every failing reason reported (``PreflightFailed``).

Checks per vehicle:
- connected (heartbeat within ``heartbeat_timeout_s``);
- armable (MAVSDK health ``is_armable``);
- GPS and home: global position OK, home position OK and known;
- battery at least ``battery_min_pct``;
- home within ``home_tolerance_m`` of the plan's launch point, compared in the plan ENU frame
  through ``planner.frames`` (the vehicle's home from HOME_POSITION, lat/lon/alt);
- PX4 failsafe parameters set to safe values, then read back:
  ``COM_OBL_RC_ACT = 5`` (offboard loss -> Hold; PX4's default 0 falls back to Position mode and
  sinks the vehicle with no RC), ``COM_RCL_EXCEPT`` with bit value 4 set (ignore RC loss in
  offboard; value 2 is the Auto bit, a common mistake; other bits kept), ``NAV_DLL_ACT`` =
  ``FlightTolerances.datalink_loss_action`` (default 1 Hold; 2 Return would send every vehicle to
  the same RTL altitude, so Hold is the fleet-safe choice), when it is 0 (disabled).
- ``COM_OF_LOSS_T`` = ``FlightTolerances.offboard_loss_timeout_s`` (default 1.0 s, PX4's
  default, set explicitly because a vehicle may carry a longer one), read back: a frozen, killed
  or GIL-stalled ground process stops every setpoint on the wire (MAVSDK's re-send included),
  PX4 declares offboard loss this long after the last one (1.05-1.09 s measured at 1.0 s on SIH)
  and switches to Hold (``COM_OBL_RC_ACT`` 5), so every vehicle holds within 1.5 s. Hold is
  also the action that stays latched when stale setpoints come back after the freeze (PX4
  clears a Hold failsafe only on a mode change; the Position fallback 0 returns to OFFBOARD by
  itself, see the recorded exchange section 6), so the mission stays paused until an operator
  resumes it.
"""

from __future__ import annotations

import asyncio
import logging
import math

import numpy as np

from fleet.errors import FleetError, PreflightFailed
from fleet.vehicle import Vehicle
from planner.frames import geodetic_to_enu
from planner.params import FlightTolerances, GeoOrigin

log = logging.getLogger(__name__)

OFFBOARD_LOSS_HOLD = 5  # COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold
RC_LOSS_EXCEPT_OFFBOARD_BIT = 4  # COM_RCL_EXCEPT bit 2
OFFBOARD_LOSS_T_TOLERANCE_S = 0.005  # COM_OF_LOSS_T is a float: read-back compare


def home_offset_m(home_lla: tuple[float, float, float], launch_enu: np.ndarray,
                  plan_origin: GeoOrigin) -> float:
    """Distance (m) between a vehicle's home and its plan launch point, in the plan frame."""
    home_enu = geodetic_to_enu(np.asarray(home_lla, dtype=np.float64), plan_origin)
    return float(np.linalg.norm(home_enu - np.asarray(launch_enu, dtype=np.float64)))


async def _failsafe_params(v: Vehicle, tol: FlightTolerances) -> list[str]:
    reasons: list[str] = []
    try:
        obl = int(await v.get_param("COM_OBL_RC_ACT"))
        if obl != OFFBOARD_LOSS_HOLD:
            await v.set_param("COM_OBL_RC_ACT", OFFBOARD_LOSS_HOLD)
        rcl = int(await v.get_param("COM_RCL_EXCEPT"))
        if not rcl & RC_LOSS_EXCEPT_OFFBOARD_BIT:
            await v.set_param("COM_RCL_EXCEPT", rcl | RC_LOSS_EXCEPT_OFFBOARD_BIT)
        dll = int(await v.get_param("NAV_DLL_ACT"))
        if dll == 0:
            await v.set_param("NAV_DLL_ACT", tol.datalink_loss_action)
        # read back
        obl = int(await v.get_param("COM_OBL_RC_ACT"))
        rcl = int(await v.get_param("COM_RCL_EXCEPT"))
        dll = int(await v.get_param("NAV_DLL_ACT"))
    except FleetError as err:
        return [f"failsafe parameters: {err.reason}"]
    if obl != OFFBOARD_LOSS_HOLD:
        reasons.append(f"COM_OBL_RC_ACT reads {obl}, not {OFFBOARD_LOSS_HOLD} (Hold)")
    if not rcl & RC_LOSS_EXCEPT_OFFBOARD_BIT:
        reasons.append(f"COM_RCL_EXCEPT reads {rcl}: offboard bit (4) not set")
    if dll == 0:
        reasons.append("NAV_DLL_ACT reads 0: no data-link-loss action")
    log.info("%s: failsafes COM_OBL_RC_ACT=%d COM_RCL_EXCEPT=%d NAV_DLL_ACT=%d", v.id, obl, rcl,
             dll)
    return reasons


async def check_vehicle(v: Vehicle, launch_enu: np.ndarray, plan_origin: GeoOrigin,
                        tol: FlightTolerances) -> list[str]:
    """All failing reasons for one vehicle (empty when it may fly)."""
    reasons: list[str] = []
    if not v.link_ok:
        return [f"not connected (no heartbeat for {tol.heartbeat_timeout_s:.1f} s)"]
    h = v.latest("health")
    if h is None:
        reasons.append("no health telemetry")
    else:
        if not h.is_armable:
            reasons.append("not armable")
        if not h.is_global_position_ok:
            reasons.append("no GPS global position")
        if not h.is_home_position_ok:
            reasons.append("home position not OK")
    if v.armed:
        reasons.append("already armed")
    batt = v.battery_pct
    if not math.isfinite(batt):
        reasons.append("no battery telemetry")
    elif batt < tol.battery_min_pct:
        reasons.append(f"battery {batt:.0f} % below {tol.battery_min_pct:.0f} %")
    home = v.home_lla()
    if home is None:
        reasons.append("home position unknown")
    else:
        off = home_offset_m(home, launch_enu, plan_origin)
        if off > tol.home_tolerance_m:
            reasons.append(f"home is {off:.1f} m from the plan's launch point "
                           f"(tolerance {tol.home_tolerance_m:.1f} m)")
    reasons += await _failsafe_params(v, tol)
    reasons += await _offboard_loss_timeout(v, tol)
    return reasons


async def _offboard_loss_timeout(v: Vehicle, tol: FlightTolerances) -> list[str]:
    """``COM_OF_LOSS_T`` set to ``offboard_loss_timeout_s`` and read back (module docstring)."""
    want = tol.offboard_loss_timeout_s
    try:
        got = await v.get_param("COM_OF_LOSS_T", "float")
        if abs(got - want) > OFFBOARD_LOSS_T_TOLERANCE_S:
            await v.set_param("COM_OF_LOSS_T", want, "float")
            got = await v.get_param("COM_OF_LOSS_T", "float")
    except FleetError as err:
        return [f"offboard-loss timeout: {err.reason}"]
    if abs(got - want) > OFFBOARD_LOSS_T_TOLERANCE_S:
        return [f"COM_OF_LOSS_T reads {got:.2f} s, not {want:.2f} s"]
    log.info("%s: COM_OF_LOSS_T=%.2f s", v.id, got)
    return []


async def preflight(vehicles: dict[str, Vehicle], launch_enu: dict[str, np.ndarray],
                    plan_origin: GeoOrigin, tol: FlightTolerances) -> None:
    """Run every check on every vehicle at once; raise ``PreflightFailed`` with all reasons."""
    ids = list(vehicles)
    results = await asyncio.gather(*(check_vehicle(vehicles[i], launch_enu[i], plan_origin, tol)
                                     for i in ids))
    failures = {i: r for i, r in zip(ids, results, strict=True) if r}
    if failures:
        raise PreflightFailed(failures)
    log.info("preflight passed for %s", ", ".join(ids))
