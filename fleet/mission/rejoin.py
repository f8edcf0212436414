"""An operator's resume that takes back a vehicle an autopilot failsafe (not an RC pilot) put in
Hold (``VehicleRun.failsafe_mode``, recorded by the monitor when the vehicle left offboard with a
failsafe reported in its heartbeat). Each such vehicle gets a fresh in-air preflight
(``airborne_checks``), streams its current position, re-enters OFFBOARD, and flies a straight
rest-to-rest leg (``LegPath``) back to its planned position at the paused mission time; then it
follows the plan again and the clock resumes. A mode change after the failsafe (an RC pilot's
switch) clears ``failsafe_mode``: the pilot's decision stays final. Used by
``fleet.mission.fleet_mission.FleetMission.resume``."""

from __future__ import annotations

import asyncio
import logging

import numpy as np

from fleet.errors import CommandFailed, FleetError, PreflightFailed
from fleet.link.protocol import VehicleLink
from fleet.link.px4_rules import MANUAL_MODES
from fleet.mission.core import MissionCore
from fleet.mission.phases import _hover_then_offboard, _plan_limits, _wait_until
from fleet.mission.state import FleetPhase
from fleet.mission.vehicle_run import StreamMode
from fleet.params import FlightTolerances
from fleet.safety.preflight import _failsafe_params, battery_reasons
from fleet.stream.clock import Clock
from fleet.stream.setpoints import LegPath, SetpointGenerator, leg_duration_s

log = logging.getLogger(__name__)
# monitor conditions of a vehicle to be rejoined that the rejoin itself ends (it is off its
# path and out of offboard until then); every other active condition still forbids the resume
_REJOIN_CLEARS = frozenset({"fence_breach", "left_offboard"})


def _rejoin_candidates(m: MissionCore) -> list[str]:
    """Vehicles a resume would take back: held by a failsafe, in the air, linked (phase
    ``paused`` only; during the return legs a failsafe-held vehicle stays held)."""
    if m.phase is not FleetPhase.PAUSED or not m.clock.started:
        return []
    return sorted(vid for vid, r in m.runs.items() if r.failsafe_mode is not None
                  and not r.controllable and m.vehicles[vid].link_ok
                  and m.vehicles[vid].in_air)


def _resume_blocking(m: MissionCore, rejoin: list[str]) -> list[str]:
    """The monitor's active conditions that forbid a resume which rejoins ``rejoin``."""
    keep = [(k, v) for k, v in m.monitor.active
            if not (k in _REJOIN_CLEARS and set(v) <= set(rejoin))]
    return [f"{k} ({', '.join(v)})" for k, v in sorted(keep)]


async def airborne_checks(v: VehicleLink, tol: FlightTolerances) -> list[str]:
    """The preflight of a vehicle that is in the air: every failing reason (empty: may fly)."""
    if not v.link_ok:
        return [f"not connected (no MAVLink message for {v.link_age_s:.1f} s, link timeout "
                f"{tol.link_timeout_s:.1f} s)"]
    reasons: list[str] = []
    if not v.armed or not v.in_air:
        reasons.append("not armed in the air")
    h = v.latest("health")
    if h is None:
        reasons.append("no health telemetry")
    elif not h.is_global_position_ok:
        reasons.append("no GPS global position")
    if v.age_s("position_velocity_ned") > tol.heartbeat_timeout_s or v.pos_vel_enu() is None:
        reasons.append("no fresh position")
    reasons += battery_reasons(v, tol)
    if v.flight_mode in MANUAL_MODES and not v.failsafe_active:
        reasons.append(f"an RC pilot flies it ({v.flight_mode})")
    reasons += await _failsafe_params(v, tol)
    return reasons


def _rejoin_legs(m: MissionCore, vids: list[str]) -> dict[str, LegPath]:
    """Per vehicle, a straight rest-to-rest leg (plan ENU) from where it is to its planned
    position at the current (stopped) mission time, at the return speed."""
    lim = _plan_limits(m)
    tau = m.clock.state().tau_s
    out: dict[str, LegPath] = {}
    for vid in vids:
        pv = m.vehicles[vid].pos_vel_enu()
        if pv is None:
            raise CommandFailed("no position to rejoin from", vid)
        traj = m.vplans[vid].trajectory
        t = min(max(tau, 0.0), float(traj.duration_s))
        target = np.asarray(traj.position(t), dtype=np.float64)
        length = float(np.linalg.norm(target - pv[0]))
        dur = leg_duration_s(length, min(lim.v_xy_mps, m.tol.return_speed_mps), lim.a_max_mps2)
        out[vid] = LegPath(np.array([pv[0], target]), [dur], float(traj.yaw(t, 0)))
    return out


def _off_plan(m: MissionCore, vids: list[str]) -> list[str]:
    """Of ``vids``, the vehicles farther than ``rejoin_tolerance_m`` from their planned
    position at the (stopped) mission time: a resume flies them a rejoin leg first."""
    tau = m.clock.state().tau_s
    out = []
    for vid in vids:
        pv = m.vehicles[vid].pos_vel_enu()
        traj = m.vplans[vid].trajectory
        target = np.asarray(traj.position(min(max(tau, 0.0), float(traj.duration_s))))
        off_m = float(np.linalg.norm(target - pv[0])) if pv is not None else 0.0
        log.debug("%s: %.2f m from its planned position at tau %.2f s", vid, off_m, tau)
        if off_m > m.tol.rejoin_tolerance_m:
            out.append(vid)
    return out


async def _fly_rejoin_leg(m: MissionCore, paths: dict[str, LegPath]) -> None:
    """The vehicles of ``paths`` (in OFFBOARD, streaming, the mission clock stopped) fly their
    rest-to-rest leg back onto the planned position at the stopped mission time (setpoint loop
    stream mode ``rejoin``), then follow the plan again. Raises ``FleetError`` on a timeout."""
    vids = sorted(paths)
    for vid in vids:
        frame = m.vehicles[vid].frame
        assert frame is not None
        m.runs[vid].rejoin_path = paths[vid]
        m.runs[vid].rejoin_gen = SetpointGenerator(vid, paths[vid], frame)
    m.rejoin_clock = Clock(m.clock.time_source, m.tol.pause_decel_s, m.tol.resume_accel_s)
    m.rejoin_clock.start()
    for vid in vids:
        m.runs[vid].stream = StreamMode.REJOIN
    m.deadman.arm()
    duration = max(p.duration_s for p in paths.values())
    leg_m = {vid: round(float(np.linalg.norm(p.position(p.duration_s) - p.position(0.0))), 2)
             for vid, p in paths.items()}
    m.emit("rejoin", f"{', '.join(vids)} in OFFBOARD, flying {duration:.0f} s back to the "
           "planned path", duration_s=duration, vehicles=vids, leg_m=leg_m)
    rc = m.rejoin_clock
    await _wait_until(m, lambda: rc.mission_time_s >= duration + 0.5,
                     duration * 4 + m.tol.hover_timeout_s, "the planned path", interruptible=False)
    for vid in vids:
        if m.runs[vid].stream == StreamMode.REJOIN:
            m.runs[vid].stream = StreamMode.PLAN


async def _rejoin_vehicles(m: MissionCore, vids: list[str]) -> bool:
    """Fresh preflight, OFFBOARD at the current position, the leg back to the planned position
    at the paused mission time, then the plan. True when every one rejoined and nothing else
    forbids resuming; otherwise the mission stays paused and an event says why (a vehicle that
    failed its preflight is left in its Hold; one that failed later is held again)."""
    res = await asyncio.gather(*(airborne_checks(m.vehicles[vid], m.tol) for vid in vids))
    failures = {vid: r for vid, r in zip(vids, res, strict=True) if r}
    if failures:
        err = PreflightFailed(failures)
        m.emit("resume_failed", f"cannot take {', '.join(failures)} back: {err}",
               level=logging.ERROR, failures=failures)
        return False
    m.emit("rejoin_preflight_ok", f"fresh preflight passed on {', '.join(vids)}")
    try:
        await asyncio.sleep(max(0.0, m.clock.ramp_end_s() - m.clock.now_s()))  # tau stopped
        paths = _rejoin_legs(m, vids)
        await _hover_then_offboard(m, {vid: paths[vid].position(0.0) for vid in vids})
        for vid in vids:
            run = m.runs[vid]
            run.failsafe_mode = None
            run.held_by_us = False
            run.offboard_ok = True
        await _fly_rejoin_leg(m, paths)
        for vid in vids:
            m.runs[vid].controllable = True
    except FleetError as err:
        m.emit("resume_failed", f"cannot take {', '.join(vids)} back: {err}", err.vehicle_id,
               logging.ERROR)
        await m.hold_all("rejoin failed")
        return False
    blocking = m.monitor.blocking_reasons()
    if blocking:
        m.emit("resume_failed", f"{', '.join(vids)} back on the plan, but the mission stays "
               f"paused: {'; '.join(blocking)}", level=logging.WARNING)
        return False
    m.emit("rejoined", f"{', '.join(vids)} back under mission control")
    return True
