"""A vehicle's telemetry as the ground side keeps it: the latest value of every stream with its
arrival time, the link watch, status texts, the heartbeat's failsafe flag, and the quantities
read from them (flight mode, armed, position in the plan frame, ...). ``fleet.link.vehicle.Vehicle``
(the MAVSDK connection and commands) holds one as ``Vehicle.telemetry``: it binds it to the event
loop on connect (``bind_loop``), subscribes the streams with ``make_callback`` (MAVSDK's thread:
it stores; it queues onto the event loop only while someone waits) and the HEARTBEAT with
``on_heartbeat``; discrete streams are fanned out to listeners on the event loop, on change only
(see fleet.link.vehicle).

Waits on telemetry are events, not polling: a waiter registers an ``asyncio.Event`` with
``add_waker``; every arrival of a stream in ``WAKES`` and every heartbeat sets the registered
events (one loop callback per burst, however many messages arrive before the loop runs it).
``wait_until`` and ``wait_healthy`` are built on it; a fleet-wide wait registers one event
with every vehicle (fleet.mission.phases)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
import time
from collections import deque
from collections.abc import Callable
from typing import Any, Generic, TypeVar, overload

import numpy as np
from mavsdk.plugins.telemetry import FlightMode, LandedState

from fleet.errors import FleetError
from fleet.link.pose_history import PoseHistory
from fleet.link.report_watch import POSITION_STREAM, Report, ReportWatch
from fleet.params import FlightTolerances
from fleet.stream.waits import wait_for_condition
from planner.frames import VehicleFrame

log = logging.getLogger(__name__)
MAV_STATE_CRITICAL = 5  # HEARTBEAT.system_status while a PX4 failsafe is active (6: emergency)
PX4_MAIN_MODE_OFFBOARD = 6  # HEARTBEAT.custom_mode >> 16 in OFFBOARD
STREAMS = ("position", "position_velocity_ned", "heading", "battery", "flight_mode",
           "health", "armed", "in_air", "landed_state", "status_text", "home")
DISCRETE = frozenset({"flight_mode", "armed", "landed_state", "status_text", "in_air"})
#: the streams whose arrival wakes a wait (``add_waker``): what a wait's condition reads (mode,
#: armed, landed, in air, texts, NED position and velocity, health, home); the 50 Hz global
#: position and heading and the battery do not, so a fleet-wide wait is not woken hundreds of
#: times a second
WAKES = DISCRETE | {"position_velocity_ned", "health", "home"}
Listener = Callable[[str, str, Any], None]  # (vehicle_id, stream, value), on the event loop
STATUS_TEXT_KEEP = 64
T = TypeVar("T")


class ReadThrough(Generic[T]):
    """A read-only attribute of a link that is its ``telemetry``'s attribute of the same name:
    how ``Vehicle`` and the in-process link both give ``VehicleLink``'s telemetry snapshot
    (``flight_mode``, ``armed``, ...) while ``VehicleTelemetry`` holds it. Declared as
    ``flight_mode = ReadThrough[str]()`` in a class whose instances have ``telemetry``."""

    name = ""

    def __set_name__(self, owner: type, name: str) -> None:
        self.name = name

    @overload
    def __get__(self, obj: None, owner: type | None = None) -> ReadThrough[T]: ...

    @overload
    def __get__(self, obj: object, owner: type | None = None) -> T: ...

    def __get__(self, obj: object | None, owner: type | None = None) -> ReadThrough[T] | T:
        if obj is None:
            return self
        value: T = getattr(obj.telemetry, self.name)  # type: ignore[attr-defined]
        return value


class TelemetrySnapshot:
    """The telemetry snapshot of ``VehicleLink`` (``frame``, ``flight_mode``, ``armed``, ...),
    each attribute read through the instance's ``telemetry`` (a ``VehicleTelemetry``): declared
    once here for both links (``fleet.link.vehicle.Vehicle`` and
    ``fleet.sim.inprocess.InProcessLink``). It holds no state of its own; ``frame`` (plan ENU
    <-> vehicle NED) is set by the link once the origin is known."""

    telemetry: VehicleTelemetry
    frame = ReadThrough[VehicleFrame | None]()
    flight_mode = ReadThrough[str]()
    armed = ReadThrough[bool]()
    in_air = ReadThrough[bool]()
    landed_state = ReadThrough[str]()
    battery_pct = ReadThrough[float]()
    gps_ok = ReadThrough[bool]()
    yaw_rad = ReadThrough[float]()
    link_ok = ReadThrough[bool]()
    link_age_s = ReadThrough[float]()
    failsafe_active = ReadThrough[bool | None]()


class VehicleTelemetry:
    """The latest telemetry of vehicle ``vehicle_id`` (MAVLink system ``system_id``); times from
    ``time_fn`` (s). Owns the latest value and arrival time of every stream, the link watch's
    times, the status texts, the heartbeat's status, the listeners and wakers (and the event
    loop they run on), the pose history and ``frame`` (the plan-to-vehicle frame, set by the
    link once the origin is known)."""

    def __init__(self, vehicle_id: str, system_id: int, tol: FlightTolerances,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        self.id = vehicle_id
        self.system_id = system_id
        self.tol = tol
        self._now = time_fn
        self._latest: dict[str, tuple[Any, float]] = {}
        self._listeners: list[Listener] = []
        self._wakers: list[asyncio.Event] = []  # set on every arrival (add_waker)
        self._wake_queued = False  # a _wake is queued on the loop (coalesces bursts)
        self._loop: asyncio.AbstractEventLoop | None = None
        self.last_heartbeat_s = -math.inf
        self.last_message_s = -math.inf
        self._texts: deque[tuple[float, str]] = deque(maxlen=STATUS_TEXT_KEEP)
        self.system_status: int | None = None  # HEARTBEAT.system_status (MAV_STATE), if seen
        # the PX4 main mode of the last heartbeat and its arrival (mode_heard_since)
        self.heartbeat_main_mode: int | None = None
        self.heartbeat_mode_s = -math.inf
        self.frame: VehicleFrame | None = None
        self.pose_history = PoseHistory()  # LOCAL_POSITION_NED samples (pos_vel_enu_at)
        self.report_watch = ReportWatch()  # raw reports for the single-autopilot guard

    def now_s(self) -> float:
        """The link's clock (``time_fn``), seconds."""
        return self._now()

    def bind_loop(self, loop: asyncio.AbstractEventLoop) -> None:
        """Fan out and wake on ``loop`` (the link connected on it)."""
        self._loop = loop

    def heard_now(self) -> None:
        """Count a message (and a heartbeat) as heard now: the link watch starts from the
        connection."""
        self.last_heartbeat_s = self.last_message_s = self._now()

    def on_heartbeat(self, msg: Any, _ud: Any) -> None:
        if msg.system_id == self.system_id and msg.component_id == 1:
            self.last_heartbeat_s = self.last_message_s = self._now()
            with contextlib.suppress(AttributeError, KeyError, TypeError, ValueError):
                fields = json.loads(msg.fields_json)
                self.system_status = int(fields["system_status"])
                self.heartbeat_main_mode = (int(fields["custom_mode"]) >> 16) & 0xFF
                self.heartbeat_mode_s = self.last_heartbeat_s
            self.report_watch.add_heartbeat(self.last_heartbeat_s)
            self.arrived()

    def on_stamped(self, msg: Any, _ud: Any) -> None:
        """A MAVLink-direct message of ``fleet.link.report_watch.STAMPED`` (MAVSDK's thread):
        its boot time (and position) into ``report_watch`` while that is on."""
        watch = self.report_watch
        if not watch.active or msg.system_id != self.system_id or msg.component_id != 1:
            return
        with contextlib.suppress(AttributeError, KeyError, TypeError, ValueError):
            f = json.loads(msg.fields_json)
            lla = None
            if msg.message_name == POSITION_STREAM:
                lla = (int(f["lat"]) * 1e-7, int(f["lon"]) * 1e-7, int(f["alt"]) * 1e-3)
            watch.add_report(msg.message_name,
                             Report(self._now(), int(f["time_boot_ms"]) * 1e-3, lla))

    def mode_heard_since(self, main_mode: int, t_s: float) -> bool:
        """True when the last heartbeat arrived at or after ``t_s`` (this link's clock) and
        reports PX4 main mode ``main_mode`` (6: OFFBOARD); True as well on a link whose
        heartbeats carry no mode (no MAVLink-direct watch: the flight-mode stream alone).

        What confirms a mode switch: the flight-mode stream's latest value may be older than the
        command (PX4 reports its mode at 1 Hz and the ground may read it late), e.g. the OFFBOARD
        from before a Hold while the HOLD heartbeat is still on its way; a heartbeat that arrived
        after the command was sent was sent after PX4 handled every earlier command, so it and
        every later report are newer than the command (one link, in order)."""
        if self.heartbeat_main_mode is None:
            return True
        return self.heartbeat_mode_s >= t_s and self.heartbeat_main_mode == main_mode

    @property
    def failsafe_active(self) -> bool | None:
        """True while the autopilot reports an active failsafe (MAV_STATE_CRITICAL or worse in
        its heartbeat), None when no heartbeat status was seen."""
        if self.system_status is None:
            return None
        return self.system_status >= MAV_STATE_CRITICAL

    def make_callback(self, name: str) -> Callable[[Any, Any], None]:
        discrete = name in DISCRETE
        history = self.pose_history if name == "position_velocity_ned" else None
        wakes = name in WAKES

        def cb(value: Any, _ud: Any) -> None:
            prev = self._latest.get(name)
            now = self._now()
            self._latest[name] = (value, now)
            if history is not None:
                history.add(now, value)
            self.last_message_s = now
            if name == "status_text":
                self._texts.append((now, str(getattr(value, "text", value)).strip()))
            if discrete and self._loop is not None and (
                    name == "status_text" or prev is None or prev[0] != value):
                with contextlib.suppress(RuntimeError):  # loop closed
                    self._loop.call_soon_threadsafe(self._fan_out, name, value)
            if wakes:
                self.arrived()
        return cb

    def _fan_out(self, name: str, value: Any) -> None:
        for fn in list(self._listeners):
            try:
                fn(self.id, name, value)
            except Exception:
                log.exception("%s: telemetry listener failed", self.id)
        self._wake()  # after the listeners: a waiter may read what they set

    def add_listener(self, fn: Listener) -> None:
        self._listeners.append(fn)

    def clear_listeners(self) -> None:
        """No listener any more (the link closed)."""
        self._listeners.clear()

    # --- waiting on telemetry --------------------------------------------------------------
    def arrived(self) -> None:
        """Telemetry arrived (any thread): the waiters' events are set on the event loop."""
        loop = self._loop
        if not self._wakers or self._wake_queued or loop is None:
            return
        self._wake_queued = True
        try:
            loop.call_soon_threadsafe(self._wake)
        except RuntimeError:  # loop closed
            self._wake_queued = False

    def _wake(self) -> None:
        self._wake_queued = False
        for ev in list(self._wakers):
            ev.set()

    def add_waker(self, event: asyncio.Event) -> None:
        """Set ``event`` on the event loop at every arrival of a ``WAKES`` stream or heartbeat
        until ``remove_waker`` (call on the loop)."""
        if self._loop is None:
            self._loop = asyncio.get_running_loop()
        self._wakers.append(event)

    def remove_waker(self, event: asyncio.Event) -> None:
        with contextlib.suppress(ValueError):
            self._wakers.remove(event)

    async def wait_until(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Until ``cond()`` (True) or ``timeout_s`` passed (False); ``cond`` is checked again
        at every arrival of a ``WAKES`` stream or heartbeat (so it must depend on those only).
        An event, not a polling sleep."""
        ev = asyncio.Event()
        self.add_waker(ev)
        try:
            return await wait_for_condition(cond, ev, timeout_s)
        finally:
            self.remove_waker(ev)

    async def wait_healthy(self, timeout_s: float | None = None) -> None:
        """Until global position and home are OK, or ``FleetError`` naming what is missing."""
        timeout = self.tol.health_timeout_s if timeout_s is None else timeout_s

        def healthy() -> bool:
            h = self.latest("health")
            return bool(h is not None and h.is_global_position_ok and h.is_home_position_ok
                        and self.home_lla() is not None)
        if await self.wait_until(healthy, timeout):
            return
        h = self.latest("health")
        missing = ["telemetry"] if h is None else [
            n for n, ok in (("global position", h.is_global_position_ok),
                            ("home position", h.is_home_position_ok)) if not ok]
        raise FleetError(f"not healthy within {timeout:.0f} s: no "
                         f"{', '.join(missing) or 'home'}", self.id)

    # --- latest values -------------------------------------------------------------------
    def latest(self, name: str) -> Any:
        v = self._latest.get(name)
        return None if v is None else v[0]

    def age_s(self, name: str) -> float:
        v = self._latest.get(name)
        return math.inf if v is None else self._now() - v[1]

    @property
    def link_age_s(self) -> float:
        """Seconds since the last MAVLink message of any kind from the vehicle."""
        return self._now() - self.last_message_s

    @property
    def link_ok(self) -> bool:
        return self.link_age_s < self.tol.link_timeout_s

    def status_texts_since(self, t_s: float) -> list[str]:
        """Status texts received at or after ``t_s`` (this vehicle's clock), oldest first."""
        return [txt for t, txt in list(self._texts) if t >= t_s]

    @property
    def flight_mode(self) -> str:
        m = self.latest("flight_mode")
        return "UNKNOWN" if m is None else FlightMode(int(m)).name

    @property
    def armed(self) -> bool:
        return bool(self.latest("armed"))

    @property
    def in_air(self) -> bool:
        return bool(self.latest("in_air"))

    @property
    def landed_state(self) -> str:
        s = self.latest("landed_state")
        return "UNKNOWN" if s is None else LandedState(int(s)).name

    @property
    def battery_pct(self) -> float:
        b = self.latest("battery")
        return math.nan if b is None else float(b.remaining_percent)

    @property
    def gps_ok(self) -> bool:
        h = self.latest("health")
        return bool(h is not None and h.is_global_position_ok)

    @property
    def yaw_rad(self) -> float:
        h = self.latest("heading")  # GLOBAL_POSITION_INT hdg: same rate as the position
        return math.nan if h is None else math.radians(h.heading_deg)

    def pos_vel_ned(self) -> tuple[np.ndarray, np.ndarray] | None:
        pv = self.latest("position_velocity_ned")
        if pv is None:
            return None
        p, v = pv.position, pv.velocity
        return (np.array([p.north_m, p.east_m, p.down_m]),
                np.array([v.north_m_s, v.east_m_s, v.down_m_s]))

    def pos_vel_enu(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Position and velocity in the plan frame (needs ``frame``)."""
        pv = self.pos_vel_ned()
        if pv is None or self.frame is None:
            return None
        return self.frame.ned_to_plan_enu(pv[0]), self.frame.vector_ned_to_enu(pv[1])

    def pos_vel_enu_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Position and velocity in the plan frame at ``t_s`` (the link's clock), from the
        samples around it (fleet.link.pose_history); None out of their reach."""
        pv = self.pose_history.at(t_s)
        if pv is None or self.frame is None:
            return None
        return self.frame.ned_to_plan_enu(pv[0]), self.frame.vector_ned_to_enu(pv[1])

    def lla(self) -> tuple[float, float, float] | None:
        p = self.latest("position")
        if p is None:
            return None
        return (float(p.latitude_deg), float(p.longitude_deg), float(p.absolute_altitude_m))

    def home_lla(self) -> tuple[float, float, float] | None:
        h = self.latest("home")
        if h is None or not math.isfinite(h.latitude_deg):
            return None
        return (float(h.latitude_deg), float(h.longitude_deg), float(h.absolute_altitude_m))
