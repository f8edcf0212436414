"""FleetMission phases: connection, takeoff, offboard entry, hover, execute, return legs (the
sequence, landing and the safe end after a failure are in ``fleet.flight_sequence``)."""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from fleet.captures import CameraControl
from fleet.clock import Clock
from fleet.errors import CommandFailed, ConnectionFailed, FleetError
from fleet.feedforward import read_feed_forward
from fleet.mavsdk_runtime import ensure_thread_pool
from fleet.px4_rules import announced_takeoff_alt_m, leave_offboard_on_ground
from fleet.setpoints import LegPath, SetpointGenerator, leg_duration_s
from planner.frames import geodetic_to_enu
from planner.params import VehicleLimits

if TYPE_CHECKING:
    from fleet.flight import FleetMission

log = logging.getLogger(__name__)


# modes an RC pilot flies in: a vehicle switched into one of them is left to the pilot
MANUAL_MODES = frozenset({"MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED", "RATTITUDE"})



class Interrupted(Exception):
    def __init__(self, request: str) -> None:
        super().__init__(request)
        self.request = request


def _check_request(m: FleetMission) -> None:
    if m._request is not None:
        req, m._request = m._request, None
        raise Interrupted(req)


async def wait_until(m: FleetMission, cond: object, timeout_s: float, what: str,
                interruptible: bool = True) -> None:
    deadline = m.clock.now_s() + timeout_s
    while not cond():  # type: ignore[operator]
        if interruptible:
            _check_request(m)
        if m.clock.now_s() > deadline:
            raise FleetError(f"{what} not reached within {timeout_s:.0f} s")
        await asyncio.sleep(0.05)


def _fault(m: FleetMission, point: str) -> None:
    hook = m.fault_hook
    if hook is not None:
        hook(point)


async def takeoff_all(m: FleetMission) -> None:
    """Arm and take off every vehicle to its start altitude (PX4 takeoff, then offboard).

    Real-PX4 rules (measured on PX4 SIH v1.16): a vehicle left in OFFBOARD on the ground by the
    last offboard landing is switched to Hold first (PX4 refuses to arm it); the takeoff command
    waits ``param_apply_s`` after the last parameter write (PX4's navigator reads parameter
    updates at most once a second, else it climbs to the previous ``MIS_TAKEOFF_ALT``); the
    altitude PX4 announces ("Using ... takeoff altitude: X m") is checked against the one set,
    and when it differs the climb is awaited to PX4's altitude (offboard then brings the vehicle
    to its start point) with a ``takeoff_altitude_mismatch`` warning.
    """
    m.set_phase("takeoff")
    targets: dict[str, float] = {}
    home_z: dict[str, float] = {}
    for vid, v in m.vehicles.items():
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
        m.hover_enu[vid] = start
    vs = [m.vehicles[vid] for vid in targets]
    switched = await asyncio.gather(*(leave_offboard_on_ground(v) for v in vs))
    if any(switched):
        m.emit("left_offboard_on_ground", "switched to Hold on the ground (PX4 stays in "
               "OFFBOARD after an offboard landing and will not arm): "
               + ", ".join(v.id for v, s in zip(vs, switched, strict=True) if s))
    await asyncio.gather(*(m.vehicles[vid].set_takeoff_altitude(h) for vid, h in targets.items()))
    await asyncio.gather(*(v.wait_params_applied() for v in vs))
    m.armed_once = True  # from here on every failure ends in safe_end
    res = await asyncio.gather(*(v.arm() for v in vs), return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        await asyncio.gather(*(v.disarm() for v in m.vehicles.values() if v.armed),
                             return_exceptions=True)
        raise bad[0]
    m.emit("armed", "every vehicle armed")
    _fault(m, "arm")
    t_cmd = {v.id: v._now() for v in vs}
    res = await asyncio.gather(*(v.takeoff() for v in vs), return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        raise bad[0]
    m.emit("takeoff", "taking off", altitudes_m=targets)
    climb_to = dict(targets)
    checked: set[str] = set()

    def up() -> bool:
        _fault(m, "takeoff")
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

    await asyncio.gather(wait_until(m, up, m.tol.takeoff_timeout_s, "takeoff altitude"),
                         read_feed_forward(m))


async def enter_offboard(m: FleetMission, vids: list[str] | None = None) -> None:
    """Stream first (more than a second), then OFFBOARD, confirmed from telemetry."""
    vids = list(m.ids) if vids is None else vids
    for vid in vids:
        m.stream[vid] = "hover"
        send_hover_now(m, vid)  # MAVSDK re-sends it at 20 Hz even when the loop runs late
    await asyncio.sleep(m.tol.offboard_stream_first_s)
    await start_offboard_streaming(m, vids)
    m.offboard_ok.update(vids)
    m.deadman.arm()
    m.emit("offboard", f"OFFBOARD on {', '.join(vids)}")
    _fault(m, "offboard")


def send_hover_now(m: FleetMission, vid: str) -> None:
    """One hover setpoint (at ``hover_enu``) sent now, from the caller, not the setpoint loop."""
    gen = m.generators[vid]
    m.vehicles[vid].send_setpoint(gen.hold_at(m.hover_enu[vid], float(gen.trajectory.yaw(0.0, 0))))


async def start_offboard_streaming(m: FleetMission, vids: list[str]) -> None:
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
            send_hover_now(m, vid)
            try:
                await v.start_offboard()
                return
            except CommandFailed as err:
                if attempt == 2:
                    raise
                m.emit("offboard_retry", f"offboard start failed ({err}): streaming "
                       "setpoints again, then trying once more", vid, logging.WARNING)
                send_hover_now(m, vid)
                await asyncio.sleep(m.tol.offboard_stream_first_s)

    await asyncio.gather(*(one(vid) for vid in vids))


async def wait_hover(m: FleetMission) -> None:
    stable_since: list[float | None] = [None]

    def hovering() -> bool:
        _fault(m, "hover")
        ok = True
        for vid in m.ids:
            pv = m.vehicles[vid].pos_vel_enu()
            if pv is None or float(np.linalg.norm(pv[0] - m.hover_enu[vid])) > \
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

    await wait_until(m, hovering, m.tol.hover_timeout_s, "hover at the start points")
    m.emit("hovering", "every vehicle hovers at its start point")
    for vid in m.ids:
        m.stream[vid] = "plan"


async def execute(m: FleetMission) -> None:
    while True:
        _check_request(m)
        _fault(m, "execute")
        st = m.clock.state()
        done = st.tau_s >= m.duration_s and m.captures.all_triggered() and \
            m.captures.inflight == 0
        if done:
            return
        m._wake.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(m._wake.wait(), 0.1)


async def fly_return(m: FleetMission, interruptible_by_land: bool = False) -> None:
    """The planned return legs of every controllable vehicle in the air (see fleet.flight).
    ``interruptible_by_land``: only a ``land`` request interrupts (the safe end)."""
    m.set_phase("returning")
    vids = [vid for vid in m.ids if m.ctl_ok[vid] and m.vehicles[vid].link_ok
            and m.vehicles[vid].in_air]
    skipped = [vid for vid in m.ids if vid not in vids and m.vehicles[vid].in_air]
    if skipped:
        m.emit("return_skipped", f"not returning {', '.join(skipped)} (not under mission "
               "control: its autopilot failsafe or operator has it)", level=logging.WARNING)
    if not vids:
        return
    m.build_return(vids)
    need = [vid for vid in vids if m.stream[vid] is None or
            m.vehicles[vid].flight_mode != "OFFBOARD"]
    for vid in vids:
        m.hover_enu[vid] = m.return_paths[vid].position(0.0)
    if need:
        await enter_offboard(m, need)
    m.held_by_us.difference_update(vids)
    assert m.return_clock is not None
    m.return_clock.start()
    for vid in vids:
        m.stream[vid] = "return"
    duration = max(p.duration_s for p in m.return_paths.values())
    m.emit("return", f"flying the return legs ({duration:.0f} s)", duration_s=duration)

    def at_end() -> bool:
        _fault(m, "return")
        if interruptible_by_land and m._request is not None:
            req, m._request = m._request, None
            if req == "land":
                raise Interrupted(req)
        if m.return_stalled and not m.deadman.tripped:
            return True  # the dead-man's Hold commands ran: continue the legs (below)
        return m.return_clock is not None and m.return_clock.mission_time_s >= duration + 0.5

    while True:
        await wait_until(m, at_end, duration * 4 + m.tol.hover_timeout_s,
                         "the end of the return legs", interruptible=not interruptible_by_land)
        if not m.return_stalled:
            return
        await continue_return_after_stall(m, vids)


async def continue_return_after_stall(m: FleetMission, vids: list[str]) -> None:
    """A dead-man trip held the fleet during the return legs: the safe end never waits for an
    operator, so the held vehicles re-enter OFFBOARD (streaming first) and the return clock
    ramps on from where the stall froze it. A failure raises (the safe end lands in place)."""
    m.return_stalled = False
    held = sorted(vid for vid in vids if m.ctl_ok[vid] and m.vehicles[vid].link_ok
                  and m.vehicles[vid].in_air and (vid in m.held_by_us or m.stream[vid] is None
                                                  or m.vehicles[vid].flight_mode != "OFFBOARD"))
    m.emit("return_continued", "ground process stall during the return legs: continuing them"
           f" ({', '.join(held) or 'no vehicle to re-enter'})", level=logging.WARNING,
           vehicles=held)
    if held:
        await m._reenter_offboard(held)
        m.deadman.arm()
    if m.return_clock is not None:
        m.return_clock.resume()


def build_return_legs(m: FleetMission, vids: list[str]) -> None:
    """Synchronised climb / level / descend legs to above each launch point (plan ENU)."""
    lim = plan_limits(m)
    now = {vid: m.vehicles[vid].pos_vel_enu() for vid in vids}
    pos: dict[str, np.ndarray] = {}
    for vid, p in now.items():
        if p is None:
            raise CommandFailed("no position telemetry to plan the return from", vid)
        pos[vid] = p[0]
    order = sorted(vids, key=lambda v: float(pos[v][2]))
    step = m.safety.d_safe_m + m.safety.separation_margin_m
    base = max(float(pos[v][2]) for v in vids)
    # above every dropped vehicle's keep-out column (fleet.dropout): the level legs pass over it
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
    for vid in vids:
        yaw = m.vehicles[vid].yaw_rad
        path = LegPath(wps[vid], durs, yaw if math.isfinite(yaw) else 0.0)
        m.return_paths[vid] = path
        frame = m.vehicles[vid].frame
        assert frame is not None
        g = m.generators[vid]
        m.return_gens[vid] = SetpointGenerator(vid, path, frame, g.drag_per_s)
        m.return_gens[vid].acc_xy_gain = g.acc_xy_gain
    m.return_clock = Clock(m.clock.time_source, m.tol.pause_decel_s, m.tol.resume_accel_s)


def plan_limits(m: FleetMission) -> VehicleLimits:
    """The plan's vehicle limits (``params.limits``), or the defaults."""
    params = getattr(m.plan, "params", None) or {}
    try:
        return VehicleLimits.model_validate(params.get("limits") or {})
    except Exception:
        return VehicleLimits()


async def connect_fleet(m: FleetMission) -> None:
    """Connect every vehicle (in parallel); ``ConnectionFailed`` names the ones missing."""
    m._loop = asyncio.get_running_loop()
    ensure_thread_pool(m.tol.thread_pool_size)
    m.set_phase("connecting")
    vs = list(m.vehicles.values())
    res = await asyncio.gather(*(v.connect() for v in vs), return_exceptions=True)
    errs = [(v, r) for v, r in zip(vs, res, strict=True) if isinstance(r, BaseException)]
    if errs:
        m.set_phase("failed")
        for v, r in errs:
            m.emit("connection_failed", str(r), v.id, logging.ERROR)
        first = errs[0][1]
        if len(errs) == 1 and isinstance(first, FleetError):
            raise first
        names = ", ".join(v.id for v, _ in errs)
        raise ConnectionFailed(f"vehicles {names} did not connect: "
                               + "; ".join(str(r) for _, r in errs))
    for v in vs:
        v.add_listener(m._on_telemetry_change)
    try:
        await asyncio.gather(*(v.wait_healthy() for v in vs))
        await asyncio.gather(*(v.read_origin(m.plan.origin) for v in vs))
    except FleetError as err:
        m.set_phase("failed")
        m.emit("connection_failed", str(err), err.vehicle_id, logging.ERROR)
        raise
    for v in vs:
        assert v.frame is not None
        m.generators[v.id] = SetpointGenerator(v.id, m.vplans[v.id].trajectory,
                                                  v.frame)
        m.cameras[v.id] = CameraControl(v)
    await asyncio.gather(*(c.setup() for c in m.cameras.values()))
    for vid, cam in m.cameras.items():
        if cam.virtual and m.captures.per_vehicle[vid].captures:
            m.emit("virtual_camera", f"no camera ({cam.reason}): captures will be "
                      "recorded as virtual", vid, logging.WARNING)
    m.emit("connected", f"connected {len(vs)} vehicles", origins={
        v.id: v.origin.model_dump() if v.origin else None for v in vs})
