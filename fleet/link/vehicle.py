"""One vehicle over MAVSDK 4 (the native ctypes binding): connection, telemetry, commands.

Design (see /work/shared/reference/px4-mavsdk.md):
- Each vehicle gets its own ``mavsdk.asyncio.Mavsdk`` (ground-station configuration) holding its
  one connection, so the system that answers on a vehicle's URL is known to be that vehicle: a
  wrong system id is reported with the URL it came from, and a vehicle that never answers is
  named (``ConnectionFailed``) after ``connect_timeout_s`` (fleet.link.discovery).
- Telemetry: one subscription per stream on the synchronous plugin, whose callback (on MAVSDK's
  thread) only stores the latest value and its arrival time in the vehicle's
  ``fleet.link.telemetry.VehicleTelemetry`` (``Vehicle.telemetry``). There is no queue at all, so
  nothing accumulates when the event loop is slow or stalled, and the dead-man thread can read
  state.
  Discrete streams (flight mode, armed, landed state, status text) are fanned out to listeners on
  the event loop through ``call_soon_threadsafe``, on change only.
- Link watch: the time of the last MAVLink message of any kind from the vehicle (every telemetry
  stream callback and the HEARTBEAT, MAVLink-direct), "lost" after ``link_timeout_s``. PX4 sends
  its HEARTBEAT at 1 Hz (every ~1.01 s, jittered by its scheduler) but position at 30-50 Hz: a
  heartbeat-only watch with a 1.5 s timeout flagged false losses on real PX4.
- Parameters: PX4's navigator reads parameter updates at most once a second, so a parameter
  written less than a second after another write may not be used by the next command (observed:
  ``MIS_TAKEOFF_ALT`` ignored). ``last_param_write_s`` is kept and ``wait_params_applied()``
  waits ``param_apply_s`` past it. The read-back reads PX4's store, not the navigator's copy.
- Status texts are kept (last ``STATUS_TEXT_KEEP``) with their arrival time, so a command can
  be verified from what PX4 says (``status_texts_since``).
- The heartbeat's ``system_status`` is kept: PX4 reports MAV_STATE_CRITICAL (5) while a failsafe
  is active (it stays set in a failsafe Hold until the next mode change), so ``failsafe_active``
  tells a failsafe's Hold from an RC pilot's mode switch (which clears it).
- Blocking MAVSDK calls (commands, parameters) run through
  ``fleet.link.mavsdk_runtime.call_blocking`` with the deadline ``command_timeout_s``
  (``CommandTimeout`` past it); offboard setpoints are sent directly (the call only queues a
  message) by the vehicle's ``fleet.link.setpoint_send.SetpointSender`` (``Vehicle.setpoints``).
  Instances and plugin objects are created and released through ``fleet.link.mavsdk_runtime``
  (explicitly, never by the garbage collector).
- Every subscription is released in ``close()`` (called from ``finally`` by the owner).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import time
from collections.abc import Callable
from typing import Any, TypeVar

from mavsdk.asyncio import ComponentType, Configuration, Mavsdk, System
from mavsdk.plugins.action import Action
from mavsdk.plugins.mavlink_direct import MavlinkDirect
from mavsdk.plugins.offboard import Offboard
from mavsdk.plugins.param import Param
from mavsdk.plugins.telemetry import Telemetry

from fleet.errors import CommandFailed, CommandTimeout, ConnectionFailed, FleetError
from fleet.link.camera import CameraControl
from fleet.link.config import VehicleConfig
from fleet.link.discovery import discover_autopilot
from fleet.link.mavsdk_runtime import (
    call_blocking,
    destroy_plugin,
    ensure_thread_pool,
    forget_mavsdk,
    keep_plugin,
    new_mavsdk,
    route_mavsdk_logs,
)
from fleet.link.protocol import CameraLink
from fleet.link.report_watch import STAMPED
from fleet.link.setpoint_send import SetpointSender
from fleet.link.telemetry import (
    PX4_MAIN_MODE_OFFBOARD,
    STREAMS,
    TelemetrySnapshot,
    VehicleTelemetry,
)
from fleet.params import FlightTolerances
from fleet.stream.time_source import TimeSource
from planner.frames import VehicleFrame
from planner.params import GeoOrigin

log = logging.getLogger(__name__)
T = TypeVar("T")


class Vehicle(TelemetrySnapshot):
    """A vehicle over MAVSDK: ``await connect()``, then async commands, its telemetry
    (``telemetry``, a ``fleet.link.telemetry.VehicleTelemetry``, also read through the
    ``TelemetrySnapshot``) and its offboard setpoint send (``setpoints``, a
    ``fleet.link.setpoint_send.SetpointSender``, whose bound methods are the vehicle's send
    calls). The vehicle owns the MAVSDK instance and system, the plugins (``telemetry_plugin``,
    ``action``, ``param``, MAVLink-direct; the offboard plugin is attached to ``setpoints``), the
    subscriptions, the GPS origin, the time of the last parameter write and what the preflight
    set (``failsafe_report``)."""

    def __init__(self, config: VehicleConfig, tol: FlightTolerances,
                 time_fn: Callable[[], float] = time.monotonic) -> None:
        """``time_fn``: the link's clock (the mission's ``TimeSource.now``)."""
        self.id = config.id
        self.config = config
        self.tol = tol
        self._now = time_fn
        self.telemetry = VehicleTelemetry(config.id, config.system_id, tol, time_fn)
        # the telemetry snapshot's methods of ``VehicleLink`` are the store's own bound methods
        # (its properties are read through below)
        tel = self.telemetry
        self.now_s, self.latest, self.age_s = tel.now_s, tel.latest, tel.age_s
        self.add_listener, self.add_waker, self.remove_waker = (
            tel.add_listener, tel.add_waker, tel.remove_waker)
        self.wait_until, self.wait_healthy = tel.wait_until, tel.wait_healthy
        self.status_texts_since = tel.status_texts_since
        self.pos_vel_ned, self.pos_vel_enu = tel.pos_vel_ned, tel.pos_vel_enu
        self.pos_vel_enu_at, self.lla, self.home_lla = tel.pos_vel_enu_at, tel.lla, tel.home_lla
        self.setpoints = SetpointSender(config.id, tol)
        # the setpoint thread's calls are the sender's own bound methods: the vehicle adds no
        # call level between the prepared round and the C call (fleet.mission.setpoint_round)
        self.send_setpoint = self.setpoints.send_setpoint
        self.pack_setpoint = self.setpoints.pack_setpoint
        self.send_packed = self.setpoints.send_packed
        self.bind_packed = self.setpoints.bind_packed
        self._mavsdk: Mavsdk | None = None
        self._system: System | None = None
        self._subs: list[tuple[Any, Callable[[Any], None], Any]] = []
        self.last_param_write_s = -math.inf
        self.failsafe_report: dict[str, Any] = {}
        self.origin: GeoOrigin | None = None
        self.telemetry_plugin: Telemetry | None = None
        self.action: Action | None = None
        self.param: Param | None = None
        self._direct: MavlinkDirect | None = None
        self._watch_subs: list[Any] = []  # MAVLink-direct handles of the report watch

    # --- connection ----------------------------------------------------------------------
    async def connect(self, timeout_s: float | None = None) -> None:
        """Connect and subscribe; on any failure the MAVSDK instance is released again."""
        try:
            await self._connect(timeout_s)
        except BaseException:
            await self.close()
            raise

    async def _connect(self, timeout_s: float | None) -> None:
        timeout = self.tol.connect_timeout_s if timeout_s is None else timeout_s
        self.telemetry.bind_loop(asyncio.get_running_loop())
        ensure_thread_pool(self.tol.thread_pool_size)  # MAVSDK's blocking calls need threads
        route_mavsdk_logs()
        cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
        self._mavsdk = new_mavsdk(cfg)
        try:
            await self._mavsdk.add_any_connection(self.config.url)
        except Exception as err:
            raise ConnectionFailed(f"cannot open {self.config.url}: {err}", self.id) from err
        self._system = await discover_autopilot(self._mavsdk, self.config, self._now, timeout,
                                                self.tol.wait_recheck_s)
        raw = self._system._system
        self.telemetry_plugin = keep_plugin(Telemetry(raw))
        self.action = keep_plugin(Action(raw))
        self.setpoints.attach(keep_plugin(Offboard(raw)))
        self.param = keep_plugin(Param(raw))
        self._subscribe_all()
        try:
            self._direct = keep_plugin(MavlinkDirect(raw))
            h = self._direct.subscribe_message("HEARTBEAT", self.telemetry.on_heartbeat)
            self._subs.append((self._direct, self._direct.unsubscribe_message, h))
        except Exception as err:  # pragma: no cover - depends on the library build
            log.warning("%s: no MAVLink-direct heartbeat watch (%s); using telemetry age",
                        self.id, err)
        self.telemetry.heard_now()
        await self._set_stream_rates()
        log.info("%s: connected on %s (system id %d)", self.id, self.config.url,
                 self.config.system_id)

    async def _set_stream_rates(self) -> None:
        """GLOBAL_POSITION_INT at ``tol.global_position_rate_hz`` (see its description): fewer
        Python callbacks holding the GIL. A refusal is logged, never fatal (the autopilot's own
        rate is then used, as before)."""
        rate_hz = self.tol.global_position_rate_hz
        tel = self.telemetry_plugin
        if rate_hz is None or tel is None:
            return
        try:
            await self._call("set position rate", lambda: tel.set_rate_position(rate_hz))
        except FleetError as err:
            log.warning("%s: GLOBAL_POSITION_INT rate %.0f Hz not set (%s): the autopilot's "
                        "own rate stays", self.id, rate_hz, err)
        else:
            log.info("%s: GLOBAL_POSITION_INT asked at %.0f Hz", self.id, rate_hz)

    def _subscribe_all(self) -> None:
        tel = self.telemetry_plugin
        assert tel is not None
        for name in STREAMS:
            sub = getattr(tel, f"subscribe_{name}")
            unsub = getattr(tel, f"unsubscribe_{name}")
            handle = sub(self.telemetry.make_callback(name))
            self._subs.append((tel, unsub, handle))

    def start_report_watch(self, streams: tuple[str, ...] = STAMPED) -> bool:
        """Record what the link hears from the vehicle's system id (``telemetry.report_watch``:
        ``streams`` of the stamped ones over MAVLink-direct, and the heartbeats) from now on,
        for the single-autopilot guard (fleet.safety.single_autopilot). A no-op while on;
        False when this link cannot (not connected, no MAVLink-direct)."""
        watch = self.telemetry.report_watch
        if watch.active:
            return True
        direct = self._direct
        if direct is None:
            return False
        watch.start(self._now(), streams)
        try:
            for name in streams:
                self._watch_subs.append(direct.subscribe_message(name,
                                                                 self.telemetry.on_stamped))
        except Exception as err:  # pragma: no cover - depends on the library build
            log.warning("%s: no report watch (%s)", self.id, err)
            self.stop_report_watch()
            return False
        return True

    def stop_report_watch(self) -> None:
        """Stop recording and release the watch's subscriptions (each is a Python callback per
        message holding the GIL: ATTITUDE comes at 100 Hz from PX4). Idempotent."""
        self.telemetry.report_watch.stop()
        subs, self._watch_subs = self._watch_subs, []
        direct = self._direct
        for handle in subs:
            if direct is not None:
                with contextlib.suppress(Exception):
                    direct.unsubscribe_message(handle)

    def make_camera(self) -> CameraLink:
        """The vehicle's MAVSDK camera and gimbal (``setup()`` discovers them)."""
        return CameraControl(self)

    @property
    def system_handle(self) -> Any:
        """The connected MAVSDK system's raw handle (for more plugins: camera, gimbal), or
        None before ``connect()``."""
        return None if self._system is None else self._system._system

    async def close(self) -> None:
        """Release every subscription and the MAVSDK instance (idempotent)."""
        self.stop_report_watch()
        subs, self._subs = self._subs, []
        for _plugin, unsub, handle in subs:
            with contextlib.suppress(Exception):
                unsub(handle)
        self.telemetry.clear_listeners()
        plugins = [p for p in (self.telemetry_plugin, self.action, self.setpoints.detach(),
                               self.param, self._direct) if p is not None]
        self.telemetry_plugin = self.action = self.param = None
        self._direct = None
        for plugin in plugins:  # explicitly, never by the garbage collector (mavsdk_runtime)
            with contextlib.suppress(Exception):
                await call_blocking(lambda p=plugin: destroy_plugin(p),  # type: ignore[misc]
                                    self.tol.command_timeout_s, f"mavsdk-{self.id}")
        m, self._mavsdk = self._mavsdk, None
        if m is not None:
            with contextlib.suppress(Exception):  # a hung destroy must not keep fly alive
                await call_blocking(m.destroy, self.tol.command_timeout_s, f"mavsdk-{self.id}")
            forget_mavsdk(m)

    # --- blocking calls in the executor --------------------------------------------------
    async def _call(self, what: str, fn: Callable[[], T]) -> T:
        """``fn()`` (a blocking MAVSDK call) in the executor, given up after
        ``command_timeout_s`` with ``CommandTimeout``: a native call that never returns must
        not freeze the mission with the vehicles in the air."""
        limit_s = self.tol.command_timeout_s
        try:
            return await call_blocking(fn, limit_s, f"mavsdk-{self.id}")
        except FleetError:
            raise
        except TimeoutError as err:
            log.warning("%s: %s did not return within %.0f s: given up", self.id, what, limit_s)
            raise CommandTimeout(f"{what} did not return within {limit_s:.0f} s",
                                 self.id) from err
        except Exception as err:
            raise CommandFailed(f"{what} failed: {err}", self.id) from err

    def _need(self, plugin: T | None) -> T:
        if plugin is None:
            raise ConnectionFailed("not connected", self.id)
        return plugin

    async def read_origin(self, plan_origin: GeoOrigin) -> GeoOrigin:
        """Read the GPS global origin of the vehicle's local NED frame; sets ``frame``."""
        tel = self._need(self.telemetry_plugin)
        o = await self._call("reading the GPS global origin", tel.get_gps_global_origin)
        if not all(math.isfinite(x) for x in (o.latitude_deg, o.longitude_deg, o.altitude_m)):
            raise FleetError("the vehicle reports no GPS global origin", self.id)
        self.origin = GeoOrigin(lat=o.latitude_deg, lon=o.longitude_deg, alt=o.altitude_m)
        self.telemetry.frame = VehicleFrame(plan_origin, self.origin)
        return self.origin

    async def arm(self) -> None:
        await self._call("arm", self._need(self.action).arm)

    async def disarm(self) -> None:
        await self._call("disarm", self._need(self.action).disarm)

    async def set_takeoff_altitude(self, rel_alt_m: float) -> None:
        """Set and read back PX4's store; the navigator uses it only after its next parameter
        update (``wait_params_applied``)."""
        act = self._need(self.action)
        await self._call("set takeoff altitude", lambda: act.set_takeoff_altitude(rel_alt_m))
        self.last_param_write_s = self._now()
        deadline = self._now() + 5.0
        while True:
            got = await self._call("get takeoff altitude", act.get_takeoff_altitude)
            if abs(float(got) - rel_alt_m) < 0.05:
                return
            if self._now() > deadline:
                raise CommandFailed(f"takeoff altitude reads {got:.2f} m, set "
                                    f"{rel_alt_m:.2f} m", self.id)
            await asyncio.sleep(0.3)

    async def wait_params_applied(self) -> None:
        """Until ``param_apply_s`` has passed since the last parameter write (no-op if none)."""
        left = self.last_param_write_s + self.tol.param_apply_s - self._now()
        if left > 0:
            await asyncio.sleep(left)

    async def takeoff(self) -> None:
        """Take off to MIS_TAKEOFF_ALT, at least ``tol.param_apply_s`` after the last parameter
        write (PX4's navigator would otherwise still use the old takeoff altitude)."""
        await self.wait_params_applied()
        await self._call("takeoff", self._need(self.action).takeoff)

    async def land(self) -> None:
        await self._call("land", self._need(self.action).land)

    async def hold(self) -> None:
        await self._call("hold", self._need(self.action).hold)

    async def return_to_launch(self) -> None:
        await self._call("return to launch", self._need(self.action).return_to_launch)

    async def get_param(self, name: str, kind: str = "int") -> float:
        p = self._need(self.param)
        fn = p.get_param_int if kind == "int" else p.get_param_float
        return float(await self._call(f"reading {name}", lambda: fn(name)))

    async def set_param(self, name: str, value: float, kind: str = "int") -> None:
        p = self._need(self.param)
        try:
            if kind == "int":
                await self._call(f"setting {name}", lambda: p.set_param_int(name, int(value)))
            else:
                await self._call(f"setting {name}",
                                 lambda: p.set_param_float(name, float(value)))
        finally:
            self.last_param_write_s = self._now()

    # --- offboard (the setpoint send: ``setpoints``, fleet.link.setpoint_send) ----------
    @property
    def setpoints_sent(self) -> int:
        """Setpoints sent since the vehicle was made (``SetpointSender.sent``)."""
        return self.setpoints.sent

    async def start_offboard(self) -> None:
        """Call only after streaming setpoints for > 1 s; confirms OFFBOARD in telemetry."""
        if self.setpoints.sent == 0:
            raise CommandFailed("offboard start without setpoints streaming", self.id)
        tel = self.telemetry
        t_sent = self._now()
        await self._call("offboard start", self._need(self.setpoints.offboard).start)
        limit_s = self.tol.offboard_confirm_timeout_s
        # OFFBOARD in a report newer than the command (VehicleTelemetry.mode_heard_since): a
        # stale OFFBOARD from before a Hold would confirm at once, and the HOLD report on its way
        # would then read as the vehicle leaving offboard
        if not await tel.wait_until(lambda: tel.flight_mode == "OFFBOARD" and tel.mode_heard_since(
                PX4_MAIN_MODE_OFFBOARD, t_sent), limit_s):
            raise CommandFailed(f"not in OFFBOARD {limit_s:.0f} s after offboard start "
                                f"(mode {tel.flight_mode})", self.id)

    async def stop_offboard(self) -> None:
        """Ends MAVSDK's setpoint stream; PX4 goes to Hold."""
        await self._call("offboard stop", self._need(self.setpoints.offboard).stop)

    def emergency_hold_blocking(self) -> str:
        """Thread-safe Hold for the dead-man: stop the setpoint stream and command Hold."""
        results = []
        off = self.setpoints.offboard
        for what, fn in (("offboard stop", off.stop if off else None),
                         ("hold", self.action.hold if self.action else None)):
            if fn is None:
                continue
            try:
                fn()
                results.append(f"{what} ok")
            except Exception as err:
                results.append(f"{what}: {err}")
        return "; ".join(results)



def mavsdk_link(config: VehicleConfig, tol: FlightTolerances, time_source: TimeSource) -> Vehicle:
    """The ``fleet.link.protocol.LinkFactory`` of MAVSDK vehicles (the default of a mission)."""
    return Vehicle(config, tol, time_fn=time_source.now)
