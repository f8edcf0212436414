"""Preflight: every check on every vehicle, every failing reason reported (``PreflightFailed``).

Checks per vehicle:
- connected (a MAVLink message within ``link_timeout_s``);
- not left in OFFBOARD on the ground (PX4 keeps OFFBOARD after an offboard landing and is then
  not armable): switched to Hold first;
- armable (MAVSDK health ``is_armable``, waited for up to ``armable_timeout_s``);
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
  Only ``COM_OBL_RC_ACT`` is required; a build without one of the others is reported (absent,
  not set) rather than failed. What was set is logged and kept in ``Vehicle.failsafe_report``.
- ``COM_OF_LOSS_T`` = ``FlightTolerances.offboard_loss_timeout_s`` (default 1.0 s, PX4's
  default, set explicitly because a vehicle may carry a longer one), read back: a frozen, killed
  or GIL-stalled ground process stops every setpoint on the wire (MAVSDK's re-send included),
  PX4 declares offboard loss this long after the last one (1.05-1.09 s measured at 1.0 s on SIH)
  and switches to Hold (``COM_OBL_RC_ACT`` 5), so every vehicle holds within 1.5 s. Hold is
  also the action that stays latched when stale setpoints come back after the freeze (PX4
  clears a Hold failsafe only on a mode change; the Position fallback 0 returns to OFFBOARD by
  itself, see the recorded exchange section 6), so the mission stays paused until an operator
  resumes it.

Before all of it, and again at its end: the single-autopilot guard (fleet.safety.single_autopilot):
a vehicle whose link hears more than one autopilot with its system id fails the preflight with
``DuplicateAutopilot`` and nothing is armed.
"""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleet.errors import FleetError, PreflightFailed
from fleet.link.protocol import VehicleLink
from fleet.link.px4_rules import leave_offboard_on_ground
from fleet.params import FlightTolerances
from fleet.safety.single_autopilot import (
    raise_if_duplicates,
    start_watches,
    stop_watches,
    wait_window,
    window_left_s,
)
from planner.frames import geodetic_to_enu
from planner.params import GeoOrigin

log = logging.getLogger(__name__)

OFFBOARD_LOSS_HOLD = 5  # COM_OBL_RC_ACT: 0 Position, 1 Altitude, 2 Manual, 3 Return, 4 Land, 5 Hold
RC_LOSS_EXCEPT_OFFBOARD_BIT = 4  # COM_RCL_EXCEPT bit 2
OFFBOARD_LOSS_T_TOLERANCE_S = 0.005  # COM_OF_LOSS_T is a float: read-back compare


def home_offset_m(home_lla: tuple[float, float, float], launch_enu: np.ndarray,
                  plan_origin: GeoOrigin) -> float:
    """Distance (m) between a vehicle's home and its plan launch point, in the plan frame."""
    home_enu = geodetic_to_enu(np.asarray(home_lla, dtype=np.float64), plan_origin)
    return float(np.linalg.norm(home_enu - np.asarray(launch_enu, dtype=np.float64)))


@dataclass(frozen=True)
class FailsafeParam:
    """One PX4 failsafe parameter: ``fix(value)`` is the safe value (None: already safe)."""

    name: str
    required: bool
    fix: Callable[[int, FlightTolerances], int | None]
    why: str


FAILSAFE_PARAMS = (
    FailsafeParam("COM_OBL_RC_ACT", True,
                  lambda v, _t: None if v == OFFBOARD_LOSS_HOLD else OFFBOARD_LOSS_HOLD,
                  "offboard loss -> Hold (5)"),
    FailsafeParam("COM_RCL_EXCEPT", False,
                  lambda v, _t: None if v & RC_LOSS_EXCEPT_OFFBOARD_BIT
                  else v | RC_LOSS_EXCEPT_OFFBOARD_BIT, "ignore RC loss in offboard (bit 4)"),
    FailsafeParam("NAV_DLL_ACT", False,
                  lambda v, t: t.datalink_loss_action if v == 0 else None,
                  "data-link-loss action when disabled"),
)


async def _failsafe_params(v: VehicleLink, tol: FlightTolerances) -> list[str]:
    """Set and read back every failsafe parameter. A build may lack a parameter: an optional
    one that cannot be read is reported as absent (warning), a required one fails the check.
    What was set, already safe, or absent goes to ``v.failsafe_report`` and the log."""
    reasons: list[str] = []
    report: dict[str, Any] = {"set": {}, "unchanged": {}, "absent": []}
    for p in FAILSAFE_PARAMS:
        try:
            value = int(await v.get_param(p.name))
        except FleetError as err:
            if p.required:
                reasons.append(f"{p.name} ({p.why}) cannot be read: {err.reason}")
            else:
                report["absent"].append(p.name)
            continue
        fix = p.fix(value, tol)
        if fix is None:
            report["unchanged"][p.name] = value
            continue
        try:
            await v.set_param(p.name, fix)
            back = int(await v.get_param(p.name))
        except FleetError as err:
            reasons.append(f"{p.name}: cannot set {fix} ({p.why}): {err.reason}")
            continue
        if p.fix(back, tol) is not None:
            reasons.append(f"{p.name} reads {back} after setting {fix} ({p.why})")
        else:
            report["set"][p.name] = [value, back]
    v.failsafe_report = report
    log.info("%s: failsafe parameters set %s, already safe %s", v.id,
             ", ".join(f"{k} {a}->{b}" for k, (a, b) in report["set"].items()) or "none",
             ", ".join(f"{k}={x}" for k, x in report["unchanged"].items()) or "none")
    if report["absent"]:
        log.warning("%s: not in this autopilot build (not set): %s", v.id,
                    ", ".join(report["absent"]))
    return reasons


async def _leave_offboard(v: VehicleLink, tol: FlightTolerances) -> list[str]:
    """PX4 stays in OFFBOARD on the ground after an offboard landing and reports not armable
    until the mode changes: switch to Hold and wait for the health to follow."""
    try:
        if not await leave_offboard_on_ground(v):
            return []
    except FleetError as err:
        return [f"in OFFBOARD on the ground and Hold failed: {err.reason}"]

    def armable() -> bool:
        h = v.latest("health")
        return bool(h is not None and h.is_armable)
    # still not armable after the wait: the armable check that follows reports it
    await v.wait_until(armable, tol.offboard_confirm_timeout_s)
    return []


async def _wait_armable(v: VehicleLink, tol: FlightTolerances) -> None:
    """PX4 reports healthy position and home a few seconds before it is armable (SIH: armable
    ~10 s after boot, later under load), and a mode change on the ground (OFFBOARD -> Hold
    after an offboard landing) can clear its health bits for a moment (seen in CI: "no GPS
    global position" right after the switch): wait up to ``armable_timeout_s`` until armable,
    global position and home are all OK; the checks that follow report what is still not."""
    def ready() -> bool:
        h = v.latest("health")
        return bool(h is not None and h.is_armable and h.is_global_position_ok
                    and h.is_home_position_ok)
    await v.wait_until(ready, tol.armable_timeout_s)  # not yet: the checks that follow say why


def battery_reasons(v: VehicleLink, tol: FlightTolerances) -> list[str]:
    """Why the vehicle's battery forbids flying (no telemetry, below ``battery_min_pct``)."""
    batt = v.battery_pct
    if not math.isfinite(batt):
        return ["no battery telemetry"]
    if batt < tol.battery_min_pct:
        return [f"battery {batt:.0f} % below {tol.battery_min_pct:.0f} %"]
    return []


async def check_vehicle(v: VehicleLink, launch_enu: np.ndarray, plan_origin: GeoOrigin,
                        tol: FlightTolerances) -> list[str]:
    """All failing reasons for one vehicle (empty when it may fly)."""
    if not v.link_ok:
        return [f"not connected (no MAVLink message for {v.link_age_s:.1f} s, timeout "
                f"{tol.link_timeout_s:.1f} s)"]
    reasons = await _leave_offboard(v, tol)
    await _wait_armable(v, tol)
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
    reasons += battery_reasons(v, tol)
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


async def _offboard_loss_timeout(v: VehicleLink, tol: FlightTolerances) -> list[str]:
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


async def preflight(vehicles: dict[str, VehicleLink], launch_enu: dict[str, np.ndarray],
                    plan_origin: GeoOrigin, tol: FlightTolerances) -> None:
    """Run every check on every vehicle at once; raise ``PreflightFailed`` with all reasons,
    ``DuplicateAutopilot`` (a ``PreflightFailed``) first when a vehicle's link hears more than
    one autopilot (the single-autopilot guard: looked at before the first command when its
    window has passed, and at the end, which is no earlier than the window)."""
    ids = list(vehicles)
    start_watches(vehicles, tol)
    try:
        if window_left_s(vehicles, tol) <= 0:
            raise_if_duplicates(vehicles, tol)  # before any command reaches the other one
        *results, _ = await asyncio.gather(
            *(check_vehicle(vehicles[i], launch_enu[i], plan_origin, tol) for i in ids),
            wait_window(vehicles, tol))
        failures = {i: r for i, r in zip(ids, results, strict=True) if r}
        raise_if_duplicates(vehicles, tol, failures)
    finally:
        stop_watches(vehicles)
    if failures:
        raise PreflightFailed(failures)
    log.info("preflight passed for %s", ", ".join(ids))
