"""Taking vehicles back under mission control.

Two cases, both on a ``fleet.flight.FleetMission``:

- ``RecoveryMission``: a ground station restarted after a crash attaches to the vehicles of an
  interrupted mission that may still be in the air. ``connect()`` connects every vehicle and
  reads its GPS origin, without health wait, preflight, arming or camera set-up; a vehicle that
  does not answer within ``connect_timeout_s`` is left out (``unreachable``: reported, never
  counted as landed) so the others can be brought down (while none answers, it keeps trying).
  ``preflight()`` only reads and reports each vehicle's state (event ``recovered``). PX4 held
  the vehicles when the old setpoint stream stopped (offboard-loss failsafe, COM_OBL_RC_ACT = 5
  Hold, set by the first run's preflight); the recovered mission streams nothing until told.
  ``run()`` then waits in phase ``recovering`` for ``return_home()`` (planned separated return
  legs from where the vehicles are, fleet.flight_phases.fly_return, then land), ``abort()``
  (Hold, return, ends ``aborted``) or ``land()`` (land in place). Vehicles on the ground stay
  there; a vehicle in a manual mode with no failsafe active is an RC pilot's and is left to the
  pilot. When every vehicle is down already, it ends at once.
- ``rejoin_vehicles``: an operator's ``resume`` of a paused mission may take back a vehicle that
  an autopilot failsafe (not an RC pilot) put in Hold (``FleetMission.failsafe_held``, recorded
  by the monitor when the vehicle left offboard with a failsafe reported in its heartbeat). Each
  such vehicle gets a fresh in-air preflight (``airborne_checks``), streams its current position,
  re-enters OFFBOARD, and flies a straight rest-to-rest leg (``LegPath``) back to its planned
  position at the paused mission time; then it follows the plan again and the clock resumes.
  A mode change after the failsafe (an RC pilot's switch) removes it from ``failsafe_held``:
  the pilot's decision stays final.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any

import numpy as np

from fleet.clock import Clock
from fleet.errors import CommandFailed, FleetError, PreflightFailed
from fleet.flight import FleetMission
from fleet.flight_phases import (
    MANUAL_MODES,
    Interrupted,
    fly_return,
    plan_limits,
    send_hover_now,
    start_offboard_streaming,
    wait_until,
)
from fleet.flight_sequence import land_all
from fleet.flight_types import FlightResult
from fleet.mavsdk_runtime import ensure_thread_pool
from fleet.preflight import _failsafe_params, battery_reasons
from fleet.setpoints import LegPath, SetpointGenerator, leg_duration_s
from fleet.vehicle import Vehicle
from planner.params import FlightTolerances

log = logging.getLogger(__name__)
# monitor conditions of a vehicle to be rejoined that the rejoin itself ends (it is off its
# path and out of offboard until then); every other active condition still forbids the resume
REJOIN_CLEARS = frozenset({"fence_breach", "left_offboard"})


def vehicle_report(v: Vehicle) -> dict[str, Any]:
    """What a recovering ground station knows of one vehicle (JSON-ready)."""
    pv = v.pos_vel_enu()
    if not v.link_ok:
        word = "not connected"
    elif v.in_air:
        word = "in_air"
    elif v.armed:
        word = "armed_on_ground"
    else:
        word = "on_ground"
    return {"state": word, "connected": v.link_ok, "armed": v.armed, "in_air": v.in_air,
            "flight_mode": v.flight_mode, "failsafe": v.failsafe_active,
            "pos_enu": [round(float(x), 2) for x in pv[0]] if pv else None,
            "battery_pct": v.battery_pct}


class RecoveryMission(FleetMission):
    """A FleetMission attached to an interrupted mission's vehicles (see the module docstring)."""

    recovered: dict[str, dict[str, Any]]
    unreachable: set[str]

    async def connect(self) -> None:
        self.unreachable = set()
        await attach_fleet(self)

    def result(self) -> FlightResult:
        """As FleetMission's, but a vehicle that never answered is not reported landed."""
        res = super().result()
        for vid in getattr(self, "unreachable", set()):
            res.landed[vid] = False
        return res

    async def preflight(self) -> None:
        """No preflight and no arming: the vehicles may be flying. Reads and reports each one."""
        self.recovered = {vid: vehicle_report(v) for vid, v in self.vehicles.items()}
        for vid, v in self.vehicles.items():
            if v.flight_mode in MANUAL_MODES and not v.failsafe_active:
                self.ctl_ok[vid] = False  # an RC pilot flies it
        airborne = [vid for vid, r in self.recovered.items() if r["in_air"]]
        self.emit("recovered", f"attached to {len(self.vehicles)} vehicles, "
                  f"{len(airborne)} in the air ({', '.join(airborne) or 'none'}); waiting "
                  "for return or land", level=logging.WARNING, vehicles=self.recovered)

    async def _sequence(self) -> None:
        await recovery_sequence(self)


async def _attach_one(m: FleetMission, v: Vehicle) -> None:
    try:
        await v.connect()
        await v.read_origin(m.plan.origin)

        def seen() -> bool:
            return v.latest("in_air") is not None and v.latest("armed") is not None \
                and v.pos_vel_enu() is not None and v.latest("flight_mode") is not None

        await wait_until(m, seen, m.tol.health_timeout_s, "first telemetry", interruptible=False)
    except BaseException:
        await v.close()
        raise
    v.add_listener(m._on_telemetry_change)
    assert v.frame is not None
    m.generators[v.id] = SetpointGenerator(v.id, m.vplans[v.id].trajectory, v.frame)


async def attach_fleet(m: FleetMission) -> None:
    """Connect every vehicle of ``m`` without touching it. Vehicles that do not answer within
    ``connect_timeout_s`` are left out (``unreachable``, reported; their autopilot's failsafe has
    them) so the others can be brought down; while none answers at all, it keeps trying."""
    m._loop = asyncio.get_running_loop()
    ensure_thread_pool(m.tol.thread_pool_size)
    m.set_phase("recovering")
    unreachable: set[str] = getattr(m, "unreachable", set())
    while True:
        res = await asyncio.gather(*(_attach_one(m, m.vehicles[vid]) for vid in m.ids),
                                   return_exceptions=True)
        failed = []
        for vid, r in zip(m.ids, res, strict=True):
            if isinstance(r, FleetError):
                m.emit("connection_failed", str(r), vid, logging.WARNING)
                failed.append(vid)
            elif isinstance(r, BaseException):
                raise r
        if len(failed) < len(m.ids):
            break
    unreachable.update(failed)
    if failed:
        m.emit("not_connected", f"{', '.join(failed)} did not answer: left to its own failsafe, "
               "reported as not landed", level=logging.ERROR, vehicles=failed)
    m.emit("connected", f"reconnected {len(m.ids) - len(failed)} of {len(m.ids)} vehicles",
           origins={v.id: v.origin.model_dump() if v.origin else None
                    for v in m.vehicles.values()})


async def recovery_sequence(m: FleetMission) -> None:
    """Wait for return / abort / land (or every vehicle down by itself), then do it."""
    final = "landed"
    try:
        while m._request is None:
            if not any(v.in_air or v.armed for v in m.vehicles.values()):
                m.emit("recovery_down", "every vehicle is on the ground and disarmed")
                break
            m._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(m._wake.wait(), 0.1)
        req, m._request = m._request, None
        if req in ("abort", "return"):
            final = "aborted" if req == "abort" else "landed"
            try:
                await fly_return(m)
            except Interrupted as again:
                if again.request != "land":
                    raise FleetError(f"unexpected request {again.request}") from None
        await land_all(m, final)
    finally:
        m.deadman.disarm()


# --- operator resume of a failsafe-held vehicle ----------------------------------------------
def rejoin_candidates(m: FleetMission) -> list[str]:
    """Vehicles a resume would take back: held by a failsafe, in the air, linked (phase
    ``paused`` only; during the return legs a failsafe-held vehicle stays held)."""
    if m.phase != "paused" or not m.clock.started:
        return []
    return sorted(vid for vid in m.failsafe_held if not m.ctl_ok[vid]
                  and m.vehicles[vid].link_ok and m.vehicles[vid].in_air)


def resume_blocking(m: FleetMission, rejoin: list[str]) -> list[str]:
    """The monitor's active conditions that forbid a resume which rejoins ``rejoin``."""
    keep = [(k, v) for k, v in m.monitor.active
            if not (k in REJOIN_CLEARS and set(v) <= set(rejoin))]
    return [f"{k} ({', '.join(v)})" for k, v in sorted(keep)]


async def airborne_checks(v: Vehicle, tol: FlightTolerances) -> list[str]:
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


def rejoin_legs(m: FleetMission, vids: list[str]) -> dict[str, LegPath]:
    """Per vehicle, a straight rest-to-rest leg (plan ENU) from where it is to its planned
    position at the current (stopped) mission time, at the return speed."""
    lim = plan_limits(m)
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


def off_plan(m: FleetMission, vids: list[str]) -> list[str]:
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


async def fly_rejoin_leg(m: FleetMission, paths: dict[str, LegPath]) -> None:
    """The vehicles of ``paths`` (in OFFBOARD, streaming, the mission clock stopped) fly their
    rest-to-rest leg back onto the planned position at the stopped mission time (setpoint loop
    stream mode ``rejoin``), then follow the plan again. Raises ``FleetError`` on a timeout."""
    vids = sorted(paths)
    for vid in vids:
        frame = m.vehicles[vid].frame
        assert frame is not None
        m.rejoin_paths[vid] = paths[vid]
        m.rejoin_gens[vid] = SetpointGenerator(vid, paths[vid], frame)
    m.rejoin_clock = Clock(m.clock.time_source, m.tol.pause_decel_s, m.tol.resume_accel_s)
    m.rejoin_clock.start()
    for vid in vids:
        m.stream[vid] = "rejoin"
    m.deadman.arm()
    duration = max(p.duration_s for p in paths.values())
    leg_m = {vid: round(float(np.linalg.norm(p.position(p.duration_s) - p.position(0.0))), 2)
             for vid, p in paths.items()}
    m.emit("rejoin", f"{', '.join(vids)} in OFFBOARD, flying {duration:.0f} s back to the "
           "planned path", duration_s=duration, vehicles=vids, leg_m=leg_m)
    rc = m.rejoin_clock
    await wait_until(m, lambda: rc.mission_time_s >= duration + 0.5,
                     duration * 4 + m.tol.hover_timeout_s, "the planned path", interruptible=False)
    for vid in vids:
        if m.stream[vid] == "rejoin":
            m.stream[vid] = "plan"


async def rejoin_vehicles(m: FleetMission, vids: list[str]) -> bool:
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
        paths = rejoin_legs(m, vids)
        for vid in vids:
            m.hover_enu[vid] = paths[vid].position(0.0)
            m.stream[vid] = "hover"
            send_hover_now(m, vid)  # re-sent by MAVSDK even when the loop runs late
        await asyncio.sleep(m.tol.offboard_stream_first_s)
        await start_offboard_streaming(m, vids)
        for vid in vids:
            m.failsafe_held.pop(vid, None)
            m.held_by_us.discard(vid)
            m.offboard_ok.add(vid)
        await fly_rejoin_leg(m, paths)
        for vid in vids:
            m.ctl_ok[vid] = True
    except FleetError as err:
        m.emit("resume_failed", f"cannot take {', '.join(vids)} back: {err}", err.vehicle_id,
               logging.ERROR)
        await m._hold_all("rejoin failed")
        return False
    blocking = m.monitor.blocking_reasons()
    if blocking:
        m.emit("resume_failed", f"{', '.join(vids)} back on the plan, but the mission stays "
               f"paused: {'; '.join(blocking)}", level=logging.WARNING)
        return False
    m.emit("rejoined", f"{', '.join(vids)} back under mission control")
    return True
