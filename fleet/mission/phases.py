"""FleetMission phases: takeoff, offboard entry, hover, execute, return legs (connection is in
``fleet.mission.connect``; the sequence, landing and the safe end after a failure are in
``fleet.mission.sequence``). Functions of the mission's state (``m``, a
``fleet.mission.core.MissionCore``), through its public methods only."""

from __future__ import annotations

import asyncio
import logging
import math
from collections.abc import Callable

import numpy as np

from fleet.errors import CommandFailed, FleetError
from fleet.link.px4_rules import announced_takeoff_alt_m, leave_offboard_on_ground
from fleet.mission.core import MissionCore
from fleet.mission.operator_requests import _Interrupted
from fleet.mission.sortie_dropout import _flying
from fleet.mission.state import FleetPhase
from fleet.mission.vehicle_run import StreamMode
from fleet.stream.clock import Clock
from fleet.stream.feedforward import read_feed_forward
from fleet.stream.setpoints import LegPath, SetpointGenerator, leg_duration_s
from planner.arrays import FloatArray
from planner.frames import geodetic_to_enu
from planner.params import VehicleLimits

log = logging.getLogger(__name__)
__all__ = ["enter_offboard"]


async def _wait_until(m: MissionCore, cond: Callable[[], bool], timeout_s: float, what: str,
                     interruptible: bool = True) -> None:
    """Until ``cond()``; ``FleetError`` after ``timeout_s``; with ``interruptible`` an operator
    request raises ``Interrupted``. Woken by the vehicles' telemetry and operator requests
    (``MissionCore.wait_until``), not a polling sleep."""
    def done() -> bool:
        if cond():
            return True
        if interruptible:
            m.requests.check()
        return False

    if not await m.wait_until(done, timeout_s):
        raise FleetError(f"{what} not reached within {timeout_s:.0f} s")


async def _takeoff_all(m: MissionCore) -> None:
    """Arm and take off every vehicle to its start altitude (PX4 takeoff, then offboard).

    Real-PX4 rules (measured on PX4 SIH v1.16): a vehicle left in OFFBOARD on the ground by the
    last offboard landing is switched to Hold first (PX4 refuses to arm it); the takeoff command
    waits ``param_apply_s`` after the last parameter write (PX4's navigator reads parameter
    updates at most once a second, else it climbs to the previous ``MIS_TAKEOFF_ALT``); the
    altitude PX4 announces ("Using ... takeoff altitude: X m") is checked against the one set,
    and when it differs the climb is awaited to PX4's altitude (offboard then brings the vehicle
    to its start point) with a ``takeoff_altitude_mismatch`` warning.
    """
    m.set_phase(FleetPhase.TAKEOFF)
    targets: dict[str, float] = {}
    home_z: dict[str, float] = {}
    for vid in _flying(m):  # a dropped vehicle is not armed again (fleet.mission.sortie_dropout)
        v = m.vehicles[vid]
        home = v.home_lla()
        if home is None:
            raise FleetError("home position unknown", vid)
        home_enu = geodetic_to_enu(np.asarray(home), m.plan.origin)
        start = np.asarray(m.vplans[vid].trajectory.position(0.0), dtype=np.float64)
        rel = float(start[2] - home_enu[2])
        if rel < 1.0:
            raise FleetError(f"start point only {rel:.1f} m above home", vid)
        targets[vid] = rel
        home_z[vid] = float(home_enu[2])
        m.runs[vid].hover_enu = start
    vs = [m.vehicles[vid] for vid in targets]
    switched = await asyncio.gather(*(leave_offboard_on_ground(v) for v in vs))
    if any(switched):
        m.emit("left_offboard_on_ground", "switched to Hold on the ground (PX4 stays in "
               "OFFBOARD after an offboard landing and will not arm): "
               + ", ".join(v.id for v, s in zip(vs, switched, strict=True) if s))
    await asyncio.gather(*(m.vehicles[vid].set_takeoff_altitude(h) for vid, h in targets.items()))
    await asyncio.gather(*(v.wait_params_applied() for v in vs))
    m.requests.check()  # a land / abort asked meanwhile: nothing is armed
    m.armed_once = True  # from here on every failure ends in safe_end
    res = await asyncio.gather(*(v.arm() for v in vs), return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        await asyncio.gather(*(v.disarm() for v in m.vehicles.values() if v.armed),
                             return_exceptions=True)
        raise bad[0]
    m.emit("armed", "every vehicle armed")
    m.fault("arm")
    t_cmd = {v.id: v.now_s() for v in vs}
    res = await asyncio.gather(*(v.takeoff() for v in vs), return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        raise bad[0]
    m.emit("takeoff", "taking off", altitudes_m=targets)
    climb_to = dict(targets)
    checked: set[str] = set()

    def up() -> bool:
        m.fault("takeoff")
        done = True
        for vid in targets:
            v = m.vehicles[vid]
            said = announced_takeoff_alt_m(v, t_cmd[vid]) if vid not in checked else None
            if said is not None:
                checked.add(vid)
                if abs(said - targets[vid]) > m.tol.takeoff_alt_tolerance_m:
                    climb_to[vid] = said
                    m.emit("takeoff_altitude_mismatch", f"the autopilot takes off to "
                           f"{said:.1f} m, not {targets[vid]:.1f} m; offboard will bring it to "
                           "its start point", vid, logging.WARNING, announced_m=said,
                           set_m=targets[vid])
                else:
                    m.emit("takeoff_altitude", f"takeoff altitude {said:.1f} m confirmed by "
                           "the autopilot", vid, announced_m=said)
            pv = v.pos_vel_enu()
            if pv is None or abs(float(pv[0][2]) - home_z[vid] - climb_to[vid]) > 1.0 or \
                    not v.in_air:
                done = False
        return done

    await asyncio.gather(_wait_until(m, up, m.tol.takeoff_timeout_s, "takeoff altitude"),
                         read_feed_forward(m))


async def enter_offboard(m: MissionCore, vids: list[str] | None = None) -> None:
    """Stream first (more than a second), then OFFBOARD, confirmed from telemetry."""
    vids = _flying(m) if vids is None else vids
    for vid in vids:
        m.runs[vid].stream = StreamMode.HOVER
        _send_hover_now(m, vid)  # MAVSDK re-sends it at 20 Hz even when the loop runs late
    await asyncio.sleep(m.tol.offboard_stream_first_s)
    await _start_offboard_streaming(m, vids)
    for vid in vids:
        m.runs[vid].offboard_ok = True
    m.deadman.arm()
    m.emit("offboard", f"OFFBOARD on {', '.join(vids)}")
    m.fault("offboard")


def _send_hover_now(m: MissionCore, vid: str) -> None:
    """One hover setpoint (at ``hover_enu``) sent now, from the caller, not the setpoint loop."""
    run = m.runs[vid]
    gen = run.gen
    if run.hover_enu is None:
        raise FleetError("no hover position to stream", vid)
    m.vehicles[vid].send_setpoint(gen.hold_at(run.hover_enu, float(gen.trajectory.yaw(0.0, 0))))


async def _hover_then_offboard(m: MissionCore, hover_enu: dict[str, FloatArray]) -> None:
    """Stream a hover setpoint at each vehicle's point (``hover_enu``: vehicle id -> (3,) ENU,
    metres) for ``offboard_stream_first_s``, then OFFBOARD on those vehicles."""
    for vid, p in hover_enu.items():
        m.runs[vid].hover_enu = p
        m.runs[vid].stream = StreamMode.HOVER
        _send_hover_now(m, vid)  # re-sent by MAVSDK even when the loop runs late
    await asyncio.sleep(m.tol.offboard_stream_first_s)
    await _start_offboard_streaming(m, list(hover_enu))


async def _reenter_offboard(m: MissionCore, vids: list[str]) -> None:
    """Stream the current position first, then OFFBOARD (vehicles we put in Hold); then they
    follow the return legs (phase RETURNING) or the plan."""
    here = {}
    for vid in vids:
        pv = m.vehicles[vid].pos_vel_enu()
        if pv is None:
            raise CommandFailed("no position to resume from", vid)
        here[vid] = pv[0]
    await _hover_then_offboard(m, here)
    for vid in vids:
        run = m.runs[vid]
        if run.home_path is not None:  # its own return (fleet.mission.battery_return)
            run.stream = StreamMode.HOME
        else:
            run.stream = StreamMode.RETURN if m.phase is FleetPhase.RETURNING \
                else StreamMode.PLAN
        run.held_by_us = False
        run.offboard_ok = True


async def _start_offboard_streaming(m: MissionCore, vids: list[str]) -> None:
    """``start_offboard`` on every vehicle of ``vids`` (streaming ``hover`` for more than a
    second already), each right after a setpoint sent synchronously: MAVSDK's ``offboard.start``
    fails locally (NO_SETPOINT_SET) when no ``set_*`` call came within its re-send window
    (~3 s), which happens when the setpoint loop ran late or not at all (a loaded machine, a
    dead-man trip). A failed start is retried once after streaming again for
    ``offboard_stream_first_s`` (PX4 denies OFFBOARD without a recent setpoint stream); a second
    failure raises (the caller's safe end lands the vehicle in place)."""

    async def one(vid: str) -> None:
        v = m.vehicles[vid]
        for attempt in (1, 2):
            _send_hover_now(m, vid)
            try:
                await v.start_offboard()
                return
            except CommandFailed as err:
                if attempt == 2:
                    raise
                m.emit("offboard_retry", f"offboard start failed ({err}): streaming "
                       "setpoints again, then trying once more", vid, logging.WARNING)
                _send_hover_now(m, vid)
                await asyncio.sleep(m.tol.offboard_stream_first_s)

    await asyncio.gather(*(one(vid) for vid in vids))


async def _wait_hover(m: MissionCore) -> None:
    stable_since: list[float | None] = [None]

    def hovering() -> bool:
        m.fault("hover")
        ok = True
        for vid in _flying(m):
            pv = m.vehicles[vid].pos_vel_enu()
            hover = m.runs[vid].hover_enu
            if pv is None or hover is None or float(np.linalg.norm(pv[0] - hover)) > \
                    m.tol.hover_tolerance_m or float(np.linalg.norm(pv[1])) > \
                    m.tol.hover_speed_max_mps:
                ok = False
        now = m.clock.now_s()
        if not ok:
            stable_since[0] = None
            return False
        t0 = stable_since[0]
        if t0 is None:
            stable_since[0] = t0 = now
        return now - t0 >= 1.0

    await _wait_until(m, hovering, m.tol.hover_timeout_s, "hover at the start points")
    m.emit("hovering", "every vehicle hovers at its start point")
    for vid in _flying(m):
        m.runs[vid].stream = StreamMode.PLAN


async def _execute(m: MissionCore) -> None:
    """Until the end of the plan with every capture triggered and done (or a request)."""
    while True:
        m.requests.check()
        m.fault("execute")
        st = m.clock.state()
        # (and no vehicle still on its own return, fleet.mission.battery_return)
        done = st.tau_s >= m.duration_s and m.captures.all_triggered() and \
            m.captures.inflight == 0 and not m.battery_returns
        if done:
            return
        await m.requests.wait(0.1)


async def _fly_return(m: MissionCore, interruptible_by_land: bool = False) -> None:
    """The planned return legs of every controllable vehicle in the air (see
    fleet.mission.fleet_mission).
    ``interruptible_by_land``: only a ``land`` request interrupts (the safe end)."""
    m.set_phase(FleetPhase.RETURNING)
    vids = [vid for vid in m.ids if m.runs[vid].controllable and m.vehicles[vid].link_ok
            and m.vehicles[vid].in_air]
    skipped = [vid for vid in m.ids if vid not in vids and m.vehicles[vid].in_air]
    if skipped:
        m.emit("return_skipped", f"not returning {', '.join(skipped)} (not under mission "
               "control: its autopilot failsafe or operator has it)", level=logging.WARNING)
    if not vids:
        return
    paths = _build_return_legs(m, vids)
    need = [vid for vid in vids if m.runs[vid].stream is None or
            m.vehicles[vid].flight_mode != "OFFBOARD"]
    for vid in vids:
        m.runs[vid].hover_enu = paths[vid].position(0.0)
    if need:
        await enter_offboard(m, need)
    for vid in vids:
        m.runs[vid].held_by_us = False
    assert m.return_clock is not None
    m.return_clock.start()
    for vid in vids:
        m.runs[vid].stream = StreamMode.RETURN
    duration = max(p.duration_s for p in paths.values())
    m.emit("return", f"flying the return legs ({duration:.0f} s)", duration_s=duration)

    def at_end() -> bool:
        m.fault("return")
        if interruptible_by_land and m.requests.take() == "land":
            raise _Interrupted("land")
        if m.return_stalled and not m.deadman.tripped:
            return True  # the dead-man's Hold commands ran: continue the legs (below)
        return m.return_clock is not None and m.return_clock.mission_time_s >= duration + 0.5

    while True:
        await _wait_until(m, at_end, duration * 4 + m.tol.hover_timeout_s,
                         "the end of the return legs", interruptible=not interruptible_by_land)
        if not m.return_stalled:
            return
        await _continue_return_after_stall(m, vids)


async def _continue_return_after_stall(m: MissionCore, vids: list[str]) -> None:
    """A dead-man trip held the fleet during the return legs: the safe end never waits for an
    operator, so the held vehicles re-enter OFFBOARD (streaming first) and the return clock
    ramps on from where the stall froze it. A failure raises (the safe end lands in place)."""
    m.return_stalled = False
    held = sorted(vid for vid in vids if m.runs[vid].controllable and m.vehicles[vid].link_ok
                  and m.vehicles[vid].in_air and (m.runs[vid].held_by_us
                                                  or m.runs[vid].stream is None
                                                  or m.vehicles[vid].flight_mode != "OFFBOARD"))
    m.emit("return_continued", "ground process stall during the return legs: continuing them"
           f" ({', '.join(held) or 'no vehicle to re-enter'})", level=logging.WARNING,
           vehicles=held)
    if held:
        await _reenter_offboard(m, held)
        m.deadman.arm()
    if m.return_clock is not None:
        m.return_clock.resume()


def _build_return_legs(m: MissionCore, vids: list[str]) -> dict[str, LegPath]:
    """Synchronised climb / level / descend legs to above each launch point (plan ENU), set on
    each vehicle's run (``return_path``, ``return_gen``) with a new ``return_clock``."""
    lim = _plan_limits(m)
    now = {vid: m.vehicles[vid].pos_vel_enu() for vid in vids}
    pos: dict[str, np.ndarray] = {}
    for vid, p in now.items():
        if p is None:
            raise CommandFailed("no position telemetry to plan the return from", vid)
        pos[vid] = p[0]
    order = sorted(vids, key=lambda v: float(pos[v][2]))
    step = m.safety.d_safe_m + m.safety.separation_margin_m
    base = max(float(pos[v][2]) for v in vids)
    # above every dropped vehicle's keep-out column (fleet.mission.dropout): the level legs pass
    # over it
    base = max([base, *[k.z_high_m + step for k in m.keepouts]])
    wps: dict[str, np.ndarray] = {}
    for rank, vid in enumerate(order):
        p0 = np.asarray(pos[vid], dtype=np.float64)
        z_t = base + rank * step
        start = np.asarray(m.vplans[vid].trajectory.position(0.0), dtype=np.float64)
        home = m.launch_enu[vid]
        wps[vid] = np.array([p0, [p0[0], p0[1], z_t], [home[0], home[1], z_t],
                             [home[0], home[1], start[2]]])
    durs = []
    for leg in range(3):
        d = 1.0
        for vid in vids:
            w = wps[vid]
            dz = w[leg + 1][2] - w[leg][2]
            L = float(np.linalg.norm(w[leg + 1] - w[leg]))
            v_max = lim.v_xy_mps if leg == 1 else (lim.v_up_mps if dz > 0 else lim.v_down_mps)
            d = max(d, leg_duration_s(L, min(v_max, m.tol.return_speed_mps), lim.a_max_mps2))
        durs.append(d)
    paths: dict[str, LegPath] = {}
    for vid in vids:
        yaw = m.vehicles[vid].yaw_rad
        path = LegPath(wps[vid], durs, yaw if math.isfinite(yaw) else 0.0)
        frame = m.vehicles[vid].frame
        assert frame is not None
        run = m.runs[vid]
        g = run.gen
        run.return_path = paths[vid] = path
        run.return_gen = SetpointGenerator(vid, path, frame, g.drag_per_s)
        run.return_gen.acc_xy_gain = g.acc_xy_gain
    m.return_clock = Clock(m.clock.time_source, m.tol.pause_decel_s, m.tol.resume_accel_s)
    return paths


def _plan_limits(m: MissionCore) -> VehicleLimits:
    """The plan's vehicle limits (``params.limits``), or the defaults."""
    params = getattr(m.plan, "params", None) or {}
    try:
        return VehicleLimits.model_validate(params.get("limits") or {})
    except Exception:
        return VehicleLimits()
