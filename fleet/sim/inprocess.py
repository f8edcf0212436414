"""``InProcessLink``: a ``fleet.link.protocol.VehicleLink`` to an ``InProcessVehicle`` (the
simulated autopilot in the ground process), with no UDP and no MAVSDK.

What MAVSDK does between a ground station and PX4, kept here so the mission cannot tell the
difference where it matters:
- telemetry: MAVSDK's streams, each delivered at the rate of the MAVLink message it comes from
  in the simulator (fleet.sim.telemetry.DEFAULT_RATES_HZ: position and heading from
  GLOBAL_POSITION_INT 50 Hz, NED position/velocity from LOCAL_POSITION_NED 30 Hz, flight mode
  and armed from the 1 Hz HEARTBEAT, health 5 Hz, landed state 5 Hz, battery 0.5 Hz, home
  0.5 Hz and on change, status texts as they come), with MAVSDK's value types, into the same
  kind of ``VehicleTelemetry`` the MAVSDK ``Vehicle`` holds (link watch, listeners on change);
- nothing in either direction while the vehicle's link is dropped: commands and parameter
  reads get no answer and fail after ``NO_ANSWER_S`` (MAVSDK: 3 tries of 0.5 s);
- offboard: ``send_setpoint`` hands the setpoint to the autopilot and re-sends the last one at
  ``RESEND_HZ`` (MAVSDK's 20 Hz) until ``stop_offboard``, which also commands Hold;
- the ground station's HEARTBEAT at 1 Hz (the autopilot's data-link-loss failsafe);
- PX4's answers: a refused command is ``CommandFailed`` with the autopilot's reason, an
  unknown parameter gets no answer (``PARAM_NO_ANSWER_S``).

Waits (connection, health, OFFBOARD confirmation) wait on an ``asyncio.Event`` set by the
delivered telemetry (``VehicleTelemetry.add_waker``), not on a polling sleep.
``links_for(fleet)`` is the ``LinkFactory`` a mission takes.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
from collections.abc import Callable
from functools import partial

import numpy as np

from fleet.errors import CommandFailed, ConnectionFailed, FleetError
from fleet.link.config import VehicleConfig
from fleet.link.protocol import CameraLink, LinkFactory
from fleet.link.report_watch import STAMPED
from fleet.link.telemetry import TelemetrySnapshot, VehicleTelemetry
from fleet.params import FlightTolerances
from fleet.sim import dynamics, px4
from fleet.sim.autopilot import ACCEPTED
from fleet.sim.inprocess_telemetry import TelemetryFeed
from fleet.sim.inprocess_vehicle import InProcessCapture, InProcessFleet, InProcessVehicle
from fleet.sim.px4 import Px4Mode
from fleet.stream.setpoints import Setpoint
from fleet.stream.time_source import TimeSource
from planner.frames import VehicleFrame
from planner.params import GeoOrigin

log = logging.getLogger(__name__)

NO_ANSWER_S = 1.5  # MAVSDK gives a command up after 3 tries of 0.5 s
PARAM_NO_ANSWER_S = 3.0  # MAVSDK's parameter timeout (PX4 does not answer an unknown name)
RESEND_HZ = 20.0  # MAVSDK re-sends the last offboard setpoint at this rate
GCS_HEARTBEAT_HZ = 1.0
RESULT_NAMES = {px4.RESULT_TEMPORARILY_REJECTED: "temporarily rejected",
                px4.RESULT_DENIED: "denied", px4.RESULT_UNSUPPORTED: "unsupported",
                px4.RESULT_FAILED: "failed"}  # MAV_RESULT, as MAVSDK reports them
class InProcessCamera:
    """The simulated vehicle's camera and gimbal as a ``CameraLink``."""

    def __init__(self, link: InProcessLink) -> None:
        self.link = link
        self.virtual = True
        self.reason = "not set up"

    async def setup(self, timeout_s: float = 5.0) -> None:
        v = self.link.sim
        if not self.link.config.has_camera:
            self.reason = "configured without a camera"
        elif not v.has_camera:
            await asyncio.sleep(timeout_s)  # MAVSDK discovers none until its timeout
            self.reason = f"no camera discovered within {timeout_s:.0f} s"
        else:
            self.virtual = False
            self.reason = "camera component 100 (in process)"

    async def point(self, pitch_rad: float, timeout_s: float) -> str:
        if self.virtual:
            return "virtual"
        if not self.link.sim.talking:
            await asyncio.sleep(min(timeout_s, NO_ANSWER_S))
            return "gimbal: no answer"
        self.link.sim.gimbal_pitch_rad = pitch_rad
        return "ok"

    async def trigger(self, timeout_s: float) -> tuple[bool, str]:
        if self.virtual:
            return True, "virtual"
        v = self.link.sim
        if not v.talking:
            await asyncio.sleep(min(timeout_s, NO_ANSWER_S))
            return False, "camera: no answer"
        with v.lock:
            v.captures.append(InProcessCapture(v.t, v.ap.pos_est_ned().copy(),
                                               v.ap.body.state.yaw_rad, v.gimbal_pitch_rad))
        return True, "ok"

    def close(self) -> None:
        self.virtual = True


class InProcessLink(TelemetrySnapshot):
    """The ground side of one ``InProcessVehicle`` (see the module docstring). Like the MAVSDK
    ``Vehicle`` it keeps its telemetry in a ``VehicleTelemetry`` (``telemetry``, filled by the
    ``TelemetryFeed``) and reads the ``VehicleLink`` snapshot through it; it owns the simulated
    vehicle found on connect, the offboard stream (the last setpoint, its next re-send, the
    count), the ground station's heartbeat time, the origin, the last parameter write and what
    the preflight set (``failsafe_report``)."""

    def __init__(self, config: VehicleConfig, tol: FlightTolerances, fleet: InProcessFleet,
                 time_fn: Callable[[], float]) -> None:
        self.id = config.id
        self.config = config
        self.tol = tol
        self.fleet = fleet
        self.telemetry = tel = VehicleTelemetry(config.id, config.system_id, tol, time_fn)
        # the snapshot's methods are the store's own bound methods (as fleet.link.vehicle's)
        self.now_s, self.latest, self.age_s = tel.now_s, tel.latest, tel.age_s
        self.add_listener, self.add_waker, self.remove_waker = (
            tel.add_listener, tel.add_waker, tel.remove_waker)
        self.wait_until, self.wait_healthy = tel.wait_until, tel.wait_healthy
        self.status_texts_since = tel.status_texts_since
        self.pos_vel_ned, self.pos_vel_enu = tel.pos_vel_ned, tel.pos_vel_enu
        self.pos_vel_enu_at, self.lla, self.home_lla = tel.pos_vel_enu_at, tel.lla, tel.home_lla
        self._sim: InProcessVehicle | None = None  # found on connect (by vehicle id)
        self.origin: GeoOrigin | None = None
        self.failsafe_report: dict[str, object] = {}
        self.last_param_write_s = -math.inf
        self.setpoints_sent = 0
        self._connected = False
        self._streaming = False
        self._setpoint: dynamics.Setpoint | None = None
        self._next_resend_s = -math.inf
        self._next_gcs_s = -math.inf
        self._feed: TelemetryFeed | None = None  # on connect

    @property
    def sim(self) -> InProcessVehicle:
        """The simulated vehicle this link talks to (``ConnectionFailed`` before connect)."""
        if self._sim is None:
            raise ConnectionFailed("not connected", self.id)
        return self._sim

    # --- the fleet's service round (after each physics step) -------------------------------
    def service(self, now_s: float) -> None:
        v = self.sim
        if not v.talking:
            return
        with v.lock:
            if now_s >= self._next_gcs_s:
                self._next_gcs_s = now_s + 1.0 / GCS_HEARTBEAT_HZ
                v.ap.on_gcs_heartbeat()
            if self._streaming and self._setpoint is not None and now_s >= self._next_resend_s:
                self._next_resend_s = now_s + 1.0 / RESEND_HZ
                v.ap.on_setpoint(self._setpoint)
            if self._feed is not None:
                self._feed.deliver(now_s)

    # --- connection ------------------------------------------------------------------------
    async def connect(self, timeout_s: float | None = None) -> None:
        timeout = self.tol.connect_timeout_s if timeout_s is None else timeout_s
        self.telemetry.bind_loop(asyncio.get_running_loop())
        found = next((v for v in self.fleet.vehicles if v.id == self.config.id), None)
        if found is None:  # nothing answers for this id: like a UDP port nobody sends to
            await asyncio.sleep(timeout)
        elif not self._connected:
            self._sim = found
            self._feed = TelemetryFeed(found, self.telemetry)
            self._connected = True
            self.fleet.served.append(self)
        tel = self.telemetry
        if found is None or not await tel.wait_until(lambda: tel.last_heartbeat_s > -math.inf,
                                                     timeout):
            raise ConnectionFailed(f"no autopilot answered on {self.config.url} (system id "
                                   f"{self.config.system_id}) within {timeout:.0f} s", self.id)
        if self.sim.system_id != self.config.system_id:
            raise ConnectionFailed(f"{self.config.url} answered with system id "
                                   f"{self.sim.system_id}, expected {self.config.system_id}",
                                   self.id)
        log.info("%s: connected in process (system id %d)", self.id, self.sim.system_id)

    async def close(self) -> None:
        self._streaming = False
        self.telemetry.clear_listeners()
        if self._connected:
            self._connected = False
            with contextlib.suppress(ValueError):
                self.fleet.served.remove(self)

    async def read_origin(self, plan_origin: GeoOrigin) -> GeoOrigin:
        await self._answer("reading the GPS global origin")
        if not self.sim.ap.booted:
            raise FleetError("the vehicle reports no GPS global origin", self.id)
        self.origin = self.sim.spec.home  # the EKF origin is the home at boot
        self.telemetry.frame = VehicleFrame(plan_origin, self.origin)
        return self.origin

    def start_report_watch(self, streams: tuple[str, ...] = STAMPED) -> bool:
        """The simulated vehicle's GLOBAL_POSITION_INT reports (boot time, position) and
        heartbeats into ``telemetry.report_watch``, as the MAVSDK link records them (one
        autopilot per link here: what the guard reads is always one autopilot's)."""
        watch = self.telemetry.report_watch
        if self._feed is None:
            return False
        if not watch.active:
            watch.start(self.now_s(), streams)
        return True

    def stop_report_watch(self) -> None:
        self.telemetry.report_watch.stop()

    def make_camera(self) -> CameraLink:
        return InProcessCamera(self)

    # --- commands --------------------------------------------------------------------------
    async def _answer(self, what: str, no_answer_s: float = NO_ANSWER_S) -> None:
        """A command round trip: nothing while the link is dropped (``CommandFailed``)."""
        await asyncio.sleep(0)
        if not self.sim.talking:
            await asyncio.sleep(no_answer_s)
            raise CommandFailed(f"{what} failed: no answer (timeout)", self.id)

    async def _command(self, what: str, fn: Callable[[], int]) -> None:
        await self._answer(what)
        with self.sim.lock:
            result = fn()
        if result != ACCEPTED:
            raise CommandFailed(f"{what} failed: {RESULT_NAMES.get(result, str(result))}", self.id)

    async def arm(self) -> None:
        await self._command("arm", lambda: self.sim.ap.arm(True))

    async def disarm(self) -> None:
        await self._command("disarm", lambda: self.sim.ap.arm(False))

    async def takeoff(self) -> None:
        await self.wait_params_applied()
        await self._command("takeoff", lambda: self.sim.ap.takeoff(
            math.nan, float(self.sim.home_lla[2])))

    async def land(self) -> None:
        def land() -> int:
            result = self.sim.ap.set_mode(Px4Mode.LAND)
            if result == ACCEPTED:
                self.sim.say(px4.SEVERITY_INFO, "Landing at current position")
            return result
        await self._command("land", land)

    async def hold(self) -> None:
        await self._command("hold", lambda: self.sim.ap.set_mode(Px4Mode.LOITER))

    async def return_to_launch(self) -> None:
        await self._command("return to launch", lambda: self.sim.ap.set_mode(Px4Mode.RTL))

    # --- parameters ------------------------------------------------------------------------
    async def get_param(self, name: str, kind: str = "int") -> float:
        await self._answer(f"reading {name}", PARAM_NO_ANSWER_S)
        if name not in self.sim.store:
            await asyncio.sleep(PARAM_NO_ANSWER_S)
            raise CommandFailed(f"reading {name} failed: no answer (timeout)", self.id)
        value = self.sim.store.get(name)
        return float(int(value)) if kind == "int" else float(value)

    async def set_param(self, name: str, value: float, kind: str = "int") -> None:
        try:
            await self._answer(f"setting {name}", PARAM_NO_ANSWER_S)
            if name not in self.sim.store:
                raise CommandFailed(f"setting {name} failed: no such parameter", self.id)
            self.sim.set_param(name, int(value) if kind == "int" else float(value))
        finally:
            self.last_param_write_s = self.now_s()

    async def set_takeoff_altitude(self, rel_alt_m: float) -> None:
        await self.set_param("MIS_TAKEOFF_ALT", rel_alt_m, "float")

    async def wait_params_applied(self) -> None:
        left = self.last_param_write_s + self.tol.param_apply_s - self.now_s()
        if left > 0:
            await asyncio.sleep(left)

    # --- offboard --------------------------------------------------------------------------
    def pack_setpoint(self, sp: Setpoint) -> Setpoint:
        return sp  # in-process: nothing to convert, no GIL to keep

    def send_packed(self, packed: Setpoint) -> None:
        self.send_setpoint(packed)

    def bind_packed(self, packed: Setpoint) -> Callable[[], None]:
        return partial(self.send_setpoint, packed)

    def send_setpoint(self, sp: Setpoint) -> None:
        self._setpoint = dynamics.Setpoint(
            np.array(sp.pos_ned, dtype=float), np.array(sp.vel_ned, dtype=float),
            np.array(sp.acc_ned, dtype=float), math.radians(float(np.float32(sp.yaw_deg))))
        self._streaming = True
        self.setpoints_sent += 1
        if self.sim.talking:
            with self.sim.lock:
                self.sim.ap.on_setpoint(self._setpoint)
            self._next_resend_s = self.now_s() + 1.0 / RESEND_HZ

    async def start_offboard(self) -> None:
        if self.setpoints_sent == 0:
            raise CommandFailed("offboard start without setpoints streaming", self.id)
        tel = self.telemetry
        t_sent = self.now_s()
        await self._command("offboard start", lambda: self.sim.ap.set_mode(Px4Mode.OFFBOARD))
        limit_s = self.tol.offboard_confirm_timeout_s
        # as fleet.link.vehicle.Vehicle: OFFBOARD in a heartbeat newer than the command
        if not await self.wait_until(lambda: self.flight_mode == "OFFBOARD" and
                                     tel.mode_heard_since(Px4Mode.OFFBOARD.value[0], t_sent),
                                     limit_s):
            raise CommandFailed(f"not in OFFBOARD {limit_s:.0f} s after offboard start "
                                f"(mode {self.flight_mode})", self.id)

    async def stop_offboard(self) -> None:
        self._streaming = False
        await self._command("offboard stop", lambda: self.sim.ap.set_mode(Px4Mode.LOITER))

    def emergency_hold_blocking(self) -> str:
        self._streaming = False
        if not self.sim.talking:
            return "offboard stop: no answer; hold: no answer"
        with self.sim.lock:
            result = self.sim.ap.set_mode(Px4Mode.LOITER)
        return "offboard stop ok; hold ok" if result == ACCEPTED else \
            f"hold: {RESULT_NAMES.get(result, str(result))}"



def links_for(fleet: InProcessFleet) -> LinkFactory:
    """The ``LinkFactory`` of a mission flying ``fleet`` (each config id names a vehicle)."""

    def make(config: VehicleConfig, tol: FlightTolerances,
             time_source: TimeSource) -> InProcessLink:
        return InProcessLink(config, tol, fleet, time_source.now)
    return make
