"""What a fleet mission needs from one vehicle: the ``VehicleLink`` protocol.

The mission (fleet.mission), the preflight (fleet.safety.preflight) and the PX4 rules
(fleet.link.px4_rules) talk to a vehicle only through this protocol, like skybrush-server's
drivers behind one interface. Two implementations:

- ``fleet.link.vehicle.Vehicle``: a real or simulated autopilot over MAVSDK (MAVLink over UDP);
- ``fleet.sim.inprocess.InProcessLink``: the simulated autopilot of fleet.sim in the same
  process and on the same event loop (no UDP, no MAVSDK), stepped from the mission's one
  ``TimeSource``, so whole missions and fault scenarios run in virtual time.

Both keep their telemetry in ``fleet.link.telemetry.VehicleTelemetry`` (the latest value of every
stream with its arrival time on the link's clock, the link watch, status texts, listeners on
change), so the snapshot half of the protocol has one implementation: each link holds one
(``telemetry``) and reads the snapshot below through it.

Semantics every implementation keeps (the mission relies on them):
- commands (``arm`` ... ``return_to_launch``, parameters) raise ``fleet.errors.CommandFailed``
  when the autopilot refuses or does not answer, ``CommandTimeout`` when the call hangs;
- ``send_setpoint`` only queues: the last setpoint is re-sent by the link (MAVSDK: 20 Hz) until
  ``stop_offboard``, also while the event loop is late;
- ``emergency_hold_blocking`` may be called from another thread (the dead-man's);
- times (``now_s``, ``status_texts_since``, ``age_s``) are on the link's clock, the mission's
  ``TimeSource``.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np

from fleet.link.config import VehicleConfig
from fleet.link.report_watch import STAMPED
from fleet.link.telemetry import Listener, VehicleTelemetry
from fleet.params import FlightTolerances
from fleet.stream.setpoints import Setpoint
from fleet.stream.time_source import TimeSource
from planner.frames import VehicleFrame
from planner.params import GeoOrigin


class CameraLink(Protocol):
    """One vehicle's camera and gimbal (``virtual``: none, captures are only recorded)."""

    virtual: bool
    reason: str  # what was found (or why there is none), for the event log

    async def setup(self, timeout_s: float = 5.0) -> None: ...

    async def point(self, pitch_rad: float, timeout_s: float) -> str:
        """Point the gimbal; "ok", "virtual", or what failed."""
        ...

    async def trigger(self, timeout_s: float) -> tuple[bool, str]:
        """Take one photo: (taken, "ok" | "virtual" | what failed)."""
        ...

    def close(self) -> None: ...


class VehicleLink(Protocol):
    """One vehicle as a fleet mission drives it (see the module docstring)."""

    id: str
    config: VehicleConfig
    tol: FlightTolerances
    origin: GeoOrigin | None
    failsafe_report: dict[str, Any]  # what the preflight set (fleet.safety.preflight)
    last_param_write_s: float
    telemetry: VehicleTelemetry  # the store the snapshot below reads (fleet.link.telemetry)

    @property
    def frame(self) -> VehicleFrame | None:
        """Plan ENU <-> vehicle NED, set by ``read_origin``."""
        ...

    @property
    def setpoints_sent(self) -> int:
        """Setpoints sent so far (``start_offboard`` refuses before the first)."""
        ...

    # --- connection ------------------------------------------------------------------------
    async def connect(self, timeout_s: float | None = None) -> None: ...

    async def close(self) -> None:
        """Release everything (idempotent; called from ``finally``)."""
        ...

    async def wait_healthy(self, timeout_s: float | None = None) -> None:
        """Until global position and home are OK, or ``FleetError`` naming what is missing."""
        ...

    async def read_origin(self, plan_origin: GeoOrigin) -> GeoOrigin:
        """The vehicle's local-frame origin; sets ``origin`` and ``frame``."""
        ...

    def make_camera(self) -> CameraLink: ...

    def start_report_watch(self, streams: tuple[str, ...] = STAMPED) -> bool:
        """Record the reports of ``streams`` (of fleet.link.report_watch.STAMPED) and the
        heartbeats the link hears from the vehicle's system id into ``telemetry.report_watch``
        from now on (a no-op while on); False when the link cannot."""
        ...

    def stop_report_watch(self) -> None:
        """Stop that recording and release what it holds (idempotent)."""
        ...

    # --- telemetry snapshot ----------------------------------------------------------------
    def now_s(self) -> float:
        """The link's clock (the mission's ``TimeSource``), seconds."""
        ...

    def latest(self, name: str) -> Any: ...

    def age_s(self, name: str) -> float: ...

    def add_listener(self, fn: Listener) -> None: ...

    async def wait_until(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Until ``cond()`` (True) or ``timeout_s`` (False), checked again at every arrival of
        the streams a condition reads (fleet.link.telemetry.WAKES) and every heartbeat (an
        event, not a polling sleep)."""
        ...

    def add_waker(self, event: asyncio.Event) -> None:
        """Set ``event`` on the event loop at every arrival of those streams (until
        ``remove_waker``): how a wait on several vehicles is woken."""
        ...

    def remove_waker(self, event: asyncio.Event) -> None: ...

    def status_texts_since(self, t_s: float) -> list[str]: ...

    def pos_vel_ned(self) -> tuple[np.ndarray, np.ndarray] | None: ...

    def pos_vel_enu(self) -> tuple[np.ndarray, np.ndarray] | None: ...

    def pos_vel_enu_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None: ...

    def lla(self) -> tuple[float, float, float] | None: ...

    def home_lla(self) -> tuple[float, float, float] | None: ...

    @property
    def flight_mode(self) -> str: ...

    @property
    def armed(self) -> bool: ...

    @property
    def in_air(self) -> bool: ...

    @property
    def landed_state(self) -> str: ...

    @property
    def battery_pct(self) -> float: ...

    @property
    def gps_ok(self) -> bool: ...

    @property
    def yaw_rad(self) -> float: ...

    @property
    def link_ok(self) -> bool: ...

    @property
    def link_age_s(self) -> float: ...

    @property
    def failsafe_active(self) -> bool | None: ...

    # --- parameters ------------------------------------------------------------------------
    async def get_param(self, name: str, kind: str = "int") -> float: ...

    async def set_param(self, name: str, value: float, kind: str = "int") -> None: ...

    async def set_takeoff_altitude(self, rel_alt_m: float) -> None: ...

    async def wait_params_applied(self) -> None: ...

    # --- commands --------------------------------------------------------------------------
    async def arm(self) -> None: ...

    async def disarm(self) -> None: ...

    async def takeoff(self) -> None: ...

    async def land(self) -> None: ...

    async def hold(self) -> None: ...

    async def return_to_launch(self) -> None: ...

    # --- offboard --------------------------------------------------------------------------
    def send_setpoint(self, sp: Setpoint) -> None: ...

    def pack_setpoint(self, sp: Setpoint) -> Any:
        """``sp`` made ready for ``send_packed`` (done before the setpoint thread sleeps)."""
        ...

    def send_packed(self, packed: Any) -> None:
        """Send what ``pack_setpoint`` made, as ``send_setpoint`` would (with
        ``FlightTolerances.setpoint_send_gil_held``: without giving up the GIL where the link
        can; fleet.link.offboard_direct)."""
        ...

    def bind_packed(self, packed: Any) -> Callable[[], None]:
        """``send_packed(packed)`` as one call, with what can be looked up before the call
        looked up now (the setpoint thread's prepared round binds it before its sleep)."""
        ...

    async def start_offboard(self) -> None: ...

    async def stop_offboard(self) -> None: ...

    def emergency_hold_blocking(self) -> str:
        """Stop the setpoint stream and command Hold, from any thread (the dead-man)."""
        ...


#: makes the link of one configured vehicle, on the mission's clock
LinkFactory = Callable[[VehicleConfig, FlightTolerances, TimeSource], VehicleLink]
