"""FleetMission phases: connection, takeoff, offboard entry, hover, execute, return, land."""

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
from fleet.mavsdk_runtime import ensure_thread_pool
from fleet.setpoints import LegPath, SetpointGenerator, leg_duration_s
from planner.frames import geodetic_to_enu
from planner.params import VehicleLimits

if TYPE_CHECKING:
    from fleet.flight import FleetMission

log = logging.getLogger(__name__)


# modes an RC pilot flies in: a vehicle switched into one of them is left to the pilot
MANUAL_MODES = frozenset({"MANUAL", "ALTCTL", "POSCTL", "ACRO", "STABILIZED", "RATTITUDE"})
# modes land_all commands a vehicle still in the air out of again (its own or PX4's holding)
RELAND_MODES = frozenset({"HOLD", "TAKEOFF", "OFFBOARD", "READY"})


class _Interrupted(Exception):
    def __init__(self, request: str) -> None:
        super().__init__(request)
        self.request = request


def _check_request(m: FleetMission) -> None:
    if m._request is not None:
        req, m._request = m._request, None
        raise _Interrupted(req)


async def _wait(m: FleetMission, cond: object, timeout_s: float, what: str,
                interruptible: bool = True) -> None:
    deadline = m.clock.now_s() + timeout_s
    while not cond():  # type: ignore[operator]
        if interruptible:
            _check_request(m)
        if m.clock.now_s() > deadline:
            raise FleetError(f"{what} not reached within {timeout_s:.0f} s")
        await asyncio.sleep(0.05)


async def fly_sequence(m: FleetMission) -> None:
    """The phases, then land. Any exception after the first arm ends in ``safe_end``: the
    vehicles in the air return on their planned separated legs when the mission clock ran (else
    they land in place), and every vehicle is waited for on the ground (bounded by
    ``land_timeout_s``, reported per vehicle); then the exception propagates."""
    final = "landed"
    try:
        try:
            await takeoff_all(m)
            await enter_offboard(m)
            await wait_hover(m)
            m.clock.start()
            m.set_phase("executing")
            m.emit("clock_started", "mission clock started", duration_s=m.duration_s)
            await execute(m)
            m.emit("plan_complete", "end of the planned trajectories reached",
                   captures_taken=m.captures.taken, captures_planned=m.captures.planned)
        except _Interrupted as intr:
            if intr.request in ("abort", "return"):
                final = "aborted" if intr.request == "abort" else "landed"
                try:
                    await fly_return(m)
                except _Interrupted as again:
                    if again.request != "land":
                        raise FleetError(f"unexpected request {again.request}") from None
            elif intr.request != "land":
                raise FleetError(f"unknown request {intr.request}") from None
        await land_all(m, final)
    except Exception as err:
        if not m.armed_once or m.safe_end_done:
            raise
        await safe_end(m, err)
        raise
    finally:
        m.deadman.disarm()


async def safe_end(m: FleetMission, err: BaseException, setpoints: bool = True) -> None:
    """End the flight on every vehicle after a failure (see ``fly_sequence``); never raises
    (but for cancellation). ``setpoints`` False: the setpoint loop is gone, land in place."""
    was = m.phase
    m.safe_end_done = True
    m.emit("safe_end", f"failure in phase {was} after arming ({err}): ending the flight "
           "on every vehicle", level=logging.ERROR, error=str(err), failed_phase=was)
    airborne = [vid for vid in m.ids if m.vehicles[vid].in_air]
    if setpoints and airborne and m.clock.started and was not in ("returning", "landing"):
        try:
            await m._hold_all(f"failure: {err}")
            await fly_return(m, interruptible_by_land=True)
        except _Interrupted:
            pass  # an operator asked to land now
        except Exception as again:
            m.emit("return_failed", f"planned return failed ({again}): landing in place",
                   level=logging.ERROR)
    try:
        await land_all(m, "failed")
    except Exception as again:  # land_all handles vehicles one by one; this is a bug
        log.exception("landing after a failure: %s", again)
        m.set_phase("failed")
    m.set_phase("failed")


def _fault(m: FleetMission, point: str) -> None:
    hook = m.fault_hook
    if hook is not None:
        hook(point)


async def takeoff_all(m: FleetMission) -> None:
    m.set_phase("takeoff")
    targets: dict[str, float] = {}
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
        m.hover_enu[vid] = start
    await asyncio.gather(*(m.vehicles[vid].set_takeoff_altitude(h) for vid, h in targets.items()))
    m.armed_once = True  # from here on every failure ends in safe_end
    res = await asyncio.gather(*(m.vehicles[vid].arm() for vid in targets),
                               return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        await asyncio.gather(*(v.disarm() for v in m.vehicles.values() if v.armed),
                             return_exceptions=True)
        raise bad[0]
    m.emit("armed", "every vehicle armed")
    _fault(m, "arm")
    res = await asyncio.gather(*(m.vehicles[vid].takeoff() for vid in targets),
                               return_exceptions=True)
    bad = [r for r in res if isinstance(r, BaseException)]
    if bad:
        raise bad[0]
    m.emit("takeoff", "taking off", altitudes_m=targets)

    def up() -> bool:
        _fault(m, "takeoff")
        for vid in targets:
            pv = m.vehicles[vid].pos_vel_enu()
            if pv is None or abs(float(pv[0][2] - m.hover_enu[vid][2])) > 1.0 or \
                    not m.vehicles[vid].in_air:
                return False
        return True

    await _wait(m, up, m.tol.takeoff_timeout_s, "takeoff altitude")


async def enter_offboard(m: FleetMission, vids: list[str] | None = None) -> None:
    """Stream first (more than a second), then OFFBOARD, confirmed from telemetry."""
    vids = list(m.ids) if vids is None else vids
    for vid in vids:
        m.stream[vid] = "hover"
    await asyncio.sleep(m.tol.offboard_stream_first_s)
    await asyncio.gather(*(m.vehicles[vid].start_offboard() for vid in vids))
    m.offboard_ok.update(vids)
    m.deadman.arm()
    m.emit("offboard", f"OFFBOARD on {', '.join(vids)}")
    _fault(m, "offboard")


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

    await _wait(m, hovering, m.tol.hover_timeout_s, "hover at the start points")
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
                raise _Interrupted(req)
        return m.return_clock is not None and m.return_clock.mission_time_s >= duration + 0.5

    await _wait(m, at_end, duration * 4 + m.tol.hover_timeout_s, "the end of the return legs",
                interruptible=not interruptible_by_land)


async def land_all(m: FleetMission, final: str) -> None:
    """Land every vehicle we may command; wait (``land_timeout_s``) until all are disarmed on
    the ground. On timeout the phase is ``failed`` and a ``land_timeout`` event names each
    vehicle not down with its state (``vehicle_state``)."""
    m.set_phase("landing")
    m.deadman.disarm()
    for vid in m.ids:
        m.stop_stream(vid)
    targets = [vid for vid in m.ids if m.vehicles[vid].link_ok and not (
        not m.ctl_ok[vid] and m.vehicles[vid].flight_mode in MANUAL_MODES)]
    others = [vid for vid in m.ids if vid not in targets]
    if others:
        m.emit("land_skipped", f"not commanding {', '.join(others)} to land (an RC pilot "
               "flies it, or no link)", level=logging.WARNING)
    # armed counts as maybe airborne: in_air comes at 1 Hz and lags a take-off by up to 1 s
    res = await asyncio.gather(*(m.vehicles[vid].land() for vid in targets
                                 if m.vehicles[vid].in_air or m.vehicles[vid].armed),
                               return_exceptions=True)
    for r in res:
        if isinstance(r, BaseException):
            m.emit("land_failed", str(r), level=logging.ERROR)
    ground_since: dict[str, float] = {}
    landing_asked = dict.fromkeys(targets, m.clock.now_s())
    disarms: set[asyncio.Task[None]] = set()

    t_start = m.clock.now_s()

    def down() -> bool:
        now = m.clock.now_s()
        all_down = True
        for vid in m.ids:
            v = m.vehicles[vid]
            if max(v.age_s("armed"), v.age_s("in_air")) >= now - t_start and v.link_ok:
                all_down = False  # wait for telemetry newer than the land command
                continue
            if v.in_air:
                all_down = False
                # still hovering in a mode of ours (Hold, take-off, offboard): ask again
                if vid in landing_asked and v.link_ok and v.flight_mode in RELAND_MODES and \
                        now - landing_asked[vid] >= m.tol.land_retry_s:
                    landing_asked[vid] = now
                    disarms.add(asyncio.get_running_loop().create_task(_reland(m, vid)))
                continue
            if v.armed:
                all_down = False
                t0 = ground_since.setdefault(vid, now)
                if now - t0 > 4.0 and v.link_ok:
                    ground_since[vid] = now + 1e9  # one disarm request
                    disarms.add(asyncio.get_running_loop().create_task(_disarm(m, vid)))
        return all_down

    try:
        await _wait(m, down, m.tol.land_timeout_s, "landing", interruptible=False)
    except FleetError as err:
        states = {vid: vehicle_state(m, vid) for vid in m.ids}
        stuck = {vid: s for vid, s in states.items() if s != "landed"}
        m.emit("land_timeout", f"{err}: " + "; ".join(f"{k} {s}" for k, s in stuck.items()),
               level=logging.ERROR, vehicles=states)
        m.set_phase("failed")
        return
    finally:
        if disarms:
            _, late = await asyncio.wait(disarms, timeout=m.tol.offboard_confirm_timeout_s)
            for t in late:
                t.cancel()
            await asyncio.gather(*disarms, return_exceptions=True)
    m.emit("landed", "every vehicle landed and disarmed")
    m.set_phase(final)


def vehicle_state(m: FleetMission, vid: str) -> str:
    """``landed`` (disarmed on the ground), else what the vehicle is doing, for reports."""
    v = m.vehicles[vid]
    if not v.armed and not v.in_air:
        return "landed"
    where = "in the air" if v.in_air else "armed on the ground"
    link = "" if v.link_ok else ", no link"
    return f"{where} (mode {v.flight_mode}{link})"


async def _reland(m: FleetMission, vid: str) -> None:
    m.emit("land_again", f"still in the air in {m.vehicles[vid].flight_mode}: land again", vid,
           logging.WARNING)
    try:
        await m.vehicles[vid].land()
    except CommandFailed as err:
        m.emit("land_failed", str(err), vid, logging.ERROR)


async def _disarm(m: FleetMission, vid: str) -> None:
    try:
        await m.vehicles[vid].disarm()
    except CommandFailed as err:
        m.emit("disarm_failed", str(err), vid, logging.WARNING)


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
        m.return_gens[vid] = SetpointGenerator(vid, path, frame)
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
