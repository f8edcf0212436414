"""One simulated PX4 vehicle: its MAVLink handling (commands, parameters, setpoints, pings).

Handled: HEARTBEAT (a GCS's, for data-link loss), COMMAND_LONG / COMMAND_INT (ACKed),
PARAM_REQUEST_READ / _LIST, PARAM_SET, SET_POSITION_TARGET_LOCAL_NED / _GLOBAL_INT, PING;
messages for component 100 go to the camera, 154 to the gimbal device.

``SimVehicle`` is driven by ``fleet.sim.fleet.SimFleet`` (one thread per vehicle): each
iteration it reads the socket, steps the physics to the clock and sends what is due. Its public
methods (fault injection, true state) are thread-safe: they take the vehicle's lock.
"""

from __future__ import annotations

import logging
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from fleet.params import SimParams
from fleet.sim import offboard, px4
from fleet.sim.autopilot import Autopilot
from fleet.sim.camera import CAMERA_COMPONENT_ID, GIMBAL_COMPONENT_ID, SimCamera
from fleet.sim.link import UdpLink, mavlink2
from fleet.sim.params import ParamStore
from fleet.sim.px4 import RESULT_ACCEPTED, RESULT_DENIED, RESULT_UNSUPPORTED, Px4Mode
from fleet.sim.telemetry import Geo, Telemetry
from planner.params import GeoOrigin

log = logging.getLogger(__name__)

FORCE_MAGIC = 21196


def _int(x: float, default: int = 0) -> int:
    """A command parameter as an int (NaN and infinities give ``default``)."""
    return int(x) if math.isfinite(x) else default


@dataclass(frozen=True)
class SimVehicleSpec:
    """One simulated vehicle. ``home`` is its geodetic home and local NED origin (EKF origin)."""

    system_id: int
    home: GeoOrigin
    vehicle_id: str | None = None  # e.g. "uav1"; default f"uav{system_id}"
    yaw_rad: float = 0.0
    has_camera: bool = True
    battery_pct: float = 100.0
    params: dict[str, float] = field(default_factory=dict)  # PX4 parameter overrides
    target_port: int | None = None  # where it sends; default SimFleet base_port + instance

    @property
    def id(self) -> str:
        return self.vehicle_id or f"uav{self.system_id}"


@dataclass(frozen=True)
class TrueState:
    """The simulator's ground truth (not what the vehicle reports: no GPS error)."""

    t_s: float
    pos_ned: np.ndarray
    vel_ned: np.ndarray
    lla: np.ndarray  # lat_deg, lon_deg, alt_m
    yaw_rad: float
    mode: Px4Mode
    armed: bool
    in_air: bool
    battery_pct: float
    link_up: bool
    gps_ok: bool
    failsafe: str | None
    gimbal_pitch_rad: float
    images_captured: int


class SimVehicle:
    def __init__(self, spec: SimVehicleSpec, instance: int, base_port: int, seed: int,
                 params: SimParams, bind_port: int = 0) -> None:
        self.spec = spec
        self.id = spec.id
        self.system_id = spec.system_id
        self.lock = threading.RLock()
        self.store = ParamStore({"MAV_SYS_ID": spec.system_id, **spec.params})
        self._texts: list[tuple[int, str]] = []
        self.ap = Autopilot(params, self.store, seed, self._queue_text)
        self.ap.body.state.yaw_rad = spec.yaw_rad
        self.ap.battery.set_pct(spec.battery_pct)
        target = spec.target_port if spec.target_port is not None else base_port + instance
        self.link = UdpLink(spec.system_id, target, bind_port)
        self.geo = Geo(spec.home)
        self._enc = self.link.encoder(1)
        self.telemetry = Telemetry(self.ap, self.geo, lambda m: self.link.send(m, 1), self._enc)
        self.camera = (SimCamera(self.ap, self.geo, self.telemetry, self.link)
                       if spec.has_camera else None)
        self._link_restore_t: float | None = None
        self._gps_restore_t: float | None = None
        self._sent_boot = False
        self.errors: list[BaseException] = []  # unexpected errors while handling messages
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat, "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command, "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_REQUEST_LIST": self._on_param_list, "PARAM_SET": self._on_param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint, "PING": self._on_ping,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_global_setpoint,
        }

    # ------------------------------------------------------------------ loop hooks
    @property
    def t(self) -> float:
        return self.ap.t

    def step(self, dt: float) -> None:
        """One physics step; faults with durations end here."""
        with self.lock:
            self.ap.step(dt)
            if self._link_restore_t is not None and self.ap.t >= self._link_restore_t:
                self._link_restore_t = None
                self.link.dropped = False
                log.info("%s: link restored", self.id)
            if self._gps_restore_t is not None and self.ap.t >= self._gps_restore_t:
                self._gps_restore_t = None
                self.ap.set_gps(True)

    def service(self) -> None:
        """Read and handle what arrived, then send what is due."""
        with self.lock:
            if self.ap.t < self.ap.timing.link_silent_s:
                self.link.receive()  # PX4's MAVLink module is not up yet: nothing in or out
                return
            for msg in self.link.receive():
                self.handle(msg)
            if not self._sent_boot and self.ap.booted:
                self._sent_boot = True
                self.link.send(self.telemetry.gps_global_origin())
            self.telemetry.tick()
            if self.camera is not None:
                self.camera.tick()
            while self._texts:
                sev, text = self._texts.pop(0)
                self.link.send(self._enc.statustext_encode(sev, text.encode()[:50]))

    def close(self) -> None:
        self.link.close()

    def _queue_text(self, severity: int, text: str) -> None:
        lvl = logging.WARNING if severity <= px4.SEVERITY_CRITICAL else logging.INFO
        log.log(lvl, "%s: %s", self.id, text)
        self._texts.append((severity, text))

    # ------------------------------------------------------------------ dispatch
    def handle(self, msg: Any) -> None:
        if msg.get_srcSystem() == self.system_id:
            return
        target_sys = getattr(msg, "target_system", 0)
        if target_sys not in (0, self.system_id):
            return
        target_comp = getattr(msg, "target_component", 0)
        if (self.camera is not None and target_comp == CAMERA_COMPONENT_ID
                and self.camera.handle(msg)):
            return
        if (self.camera is not None and target_comp == GIMBAL_COMPONENT_ID
                and self.camera.handle_gimbal_device(msg)):
            return
        if target_comp not in (0, 1) and msg.get_type() != "HEARTBEAT":
            return
        h = self._handlers.get(msg.get_type())
        if h is not None:
            try:
                h(msg)
            except (ValueError, TypeError, AttributeError, OverflowError) as err:
                log.warning("%s: cannot handle %s: %s", self.id, msg.get_type(), err)
            except Exception as err:  # a simulator bug: keep flying, but record it
                log.exception("%s: error handling %s", self.id, msg.get_type())
                self.errors.append(err)

    def _on_heartbeat(self, msg: Any) -> None:
        if msg.type == mavlink2.MAV_TYPE_GCS:
            self.ap.on_gcs_heartbeat()

    def _on_ping(self, msg: Any) -> None:
        if msg.target_system == 0:
            self.link.send(self._enc.ping_encode(msg.time_usec, msg.seq, msg.get_srcSystem(),
                                                 msg.get_srcComponent()))

    def _ack(self, msg: Any, command: int, result: int) -> None:
        self.link.send(self._enc.command_ack_encode(command, result, 0, 0, msg.get_srcSystem(),
                                                    msg.get_srcComponent()))

    def _on_command(self, msg: Any) -> None:
        cmd = msg.command
        p = [msg.param1, msg.param2, msg.param3, msg.param4]
        p5, p6, p7 = (msg.param5, msg.param6, msg.param7) if msg.get_type() == "COMMAND_LONG" \
            else (msg.x * 1e-7, msg.y * 1e-7, msg.z)
        ap = self.ap
        if cmd == mavlink2.MAV_CMD_COMPONENT_ARM_DISARM:
            result = ap.arm(p[0] > 0.5, force=_int(p[1]) == FORCE_MAGIC)
        elif cmd == mavlink2.MAV_CMD_NAV_TAKEOFF:
            result = ap.takeoff(p7, self.telemetry.home_lla[2])
        elif cmd == mavlink2.MAV_CMD_NAV_LAND:
            result = ap.set_mode(Px4Mode.LAND)
            if result == RESULT_ACCEPTED:
                self._queue_text(px4.SEVERITY_INFO, "Landing at current position")
        elif cmd == mavlink2.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            result = ap.set_mode(Px4Mode.RTL)
        elif cmd == mavlink2.MAV_CMD_DO_SET_MODE:
            mode = Px4Mode.from_main_sub(_int(p[1]), _int(p[2]))
            if mode is None:
                result = RESULT_DENIED
            elif mode is Px4Mode.TAKEOFF:
                result = ap.takeoff(math.nan, 0.0)
            else:
                result = ap.set_mode(mode)
        elif cmd == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL:
            ok = self.telemetry.set_interval(_int(p[0]), p[1])
            result = RESULT_ACCEPTED if ok else RESULT_UNSUPPORTED
        elif cmd in (mavlink2.MAV_CMD_REQUEST_MESSAGE,
                     mavlink2.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES):
            msg_id = _int(p[0]) if cmd == mavlink2.MAV_CMD_REQUEST_MESSAGE else 148
            result = self._request_message(msg_id)
        elif cmd == mavlink2.MAV_CMD_REQUEST_STORAGE_INFORMATION:
            self.link.send(self._enc.storage_information_encode(
                self.telemetry.time_boot_ms, 1, 1, 2, 0.0, 0.0, 0.0, 0.0, 0.0))
            result = RESULT_ACCEPTED
        elif self.camera is not None and self.camera.is_gimbal_command(cmd):
            result = self.camera.gimbal_command(cmd, [*p, p5, p6, p7])
        else:
            result = RESULT_UNSUPPORTED
        self._ack(msg, cmd, result)

    def _request_message(self, msg_id: int) -> int:
        tel = self.telemetry
        if msg_id == 148:
            self.link.send(self._enc.autopilot_version_encode(
                px4.AUTOPILOT_CAPABILITIES, px4.FLIGHT_SW_VERSION, 0, 0, 0, [0] * 8, [0] * 8,
                [0] * 8, 0, 0, 0x5349_4D00 + self.system_id))
            return RESULT_ACCEPTED
        if msg_id == 242:
            self.link.send(tel.home_position())
            return RESULT_ACCEPTED
        if msg_id == 49:
            self.link.send(tel.gps_global_origin())
            return RESULT_ACCEPTED
        if self.camera is not None and self.camera.answers_autopilot_request(msg_id):
            return RESULT_ACCEPTED
        from fleet.sim.telemetry import MSG_IDS

        name = MSG_IDS.get(msg_id)
        if name is not None:
            m = tel.build(name)
            if m is not None:
                self.link.send(m)
                return RESULT_ACCEPTED
        return RESULT_DENIED

    # ------------------------------------------------------------------ parameters
    def _param_value(self, name: str) -> None:
        value, ptype = self.store.wire(name)
        self.link.send(self._enc.param_value_encode(name.encode(), value, ptype,
                                                    self.store.count, self.store.index(name)))

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, bytes):
            raw = raw.decode("ascii", "ignore")
        return str(raw).rstrip("\x00")

    def _on_param_read(self, msg: Any) -> None:
        name = (self.store.name_at(msg.param_index) if msg.param_index >= 0
                else self._param_name(msg.param_id))
        if name is not None and name in self.store:
            self._param_value(name)

    def _on_param_list(self, msg: Any) -> None:
        for name in self.store.names():
            self._param_value(name)

    def _on_param_set(self, msg: Any) -> None:
        name = self._param_name(msg.param_id)
        if name not in self.store:
            return
        self.store.set_from_wire(name, msg.param_value, msg.param_type)
        log.info("%s: param %s = %s", self.id, name, self.store.get(name))
        self._param_value(name)

    # ------------------------------------------------------------------ offboard
    def _on_setpoint(self, msg: Any) -> None:
        sp = offboard.local_setpoint(msg, self.ap.body.state.yaw_rad)
        if sp is not None:
            self.ap.on_setpoint(sp)

    def _on_global_setpoint(self, msg: Any) -> None:
        sp = offboard.global_setpoint(msg, self.spec.home, float(self.telemetry.home_lla[2]),
                                      self.ap.body.state.yaw_rad)
        if sp is not None:
            self.ap.on_setpoint(sp)

    # ------------------------------------------------------------------ faults (thread-safe)
    def link_drop(self, duration_s: float) -> None:
        """Stop sending and receiving for ``duration_s`` seconds of simulated time."""
        with self.lock:
            self.link.dropped = True
            self._link_restore_t = self.ap.t + duration_s
            log.warning("%s: link dropped for %.1f s", self.id, duration_s)

    def gps_loss(self, on: bool = True, duration_s: float | None = None) -> None:
        """Lose (on=True) or regain GPS; with ``duration_s`` it comes back by itself."""
        with self.lock:
            self.ap.set_gps(not on)
            self._gps_restore_t = self.ap.t + duration_s if on and duration_s else None

    def low_battery(self, pct: float) -> None:
        """Set the remaining charge; COM_LOW_BAT_ACT applies at the thresholds."""
        with self.lock:
            self.ap.battery.set_pct(pct)
            log.warning("%s: battery set to %.0f %%", self.id, pct)

    def drift(self, vel_ned: tuple[float, float, float] | np.ndarray) -> None:
        """A velocity the vehicle moves with that its estimator does not see (NED, m/s)."""
        with self.lock:
            self.ap.drift_vel_ned = np.asarray(vel_ned, dtype=float).reshape(3)
            log.warning("%s: drifting at %s m/s NED", self.id, self.ap.drift_vel_ned.tolist())

    def slow(self, factor: float) -> None:
        """Cap the velocity limits at ``factor`` (0 < factor <= 1) of PX4's."""
        if not 0.0 < factor <= 1.0:
            raise ValueError(f"slow factor must be in (0, 1], got {factor}")
        with self.lock:
            self.ap.speed_factor = factor

    def operator_mode(self, mode: Px4Mode | str) -> None:
        """Switch mode as an RC operator would: the user intent changes, offboard is left."""
        m = Px4Mode.parse(mode) if isinstance(mode, str) else mode
        with self.lock:
            self.ap.set_mode(m, by_operator=True)
            self._queue_text(px4.SEVERITY_WARNING, f"Mode switched by RC operator: {m.name}")

    def set_param(self, name: str, value: float) -> None:
        with self.lock:
            self.store.set(name, value)

    def true_state(self) -> TrueState:
        with self.lock:
            st = self.ap.body.state
            return TrueState(
                t_s=self.ap.t, pos_ned=st.pos_ned.copy(), vel_ned=st.vel_ned.copy(),
                lla=self.geo.lla_uncached(st.pos_ned), yaw_rad=st.yaw_rad, mode=self.ap.mode,
                armed=self.ap.armed, in_air=self.ap.in_air,
                battery_pct=self.ap.battery.remaining_pct, link_up=not self.link.dropped,
                gps_ok=self.ap.gps_ok, failsafe=self.ap.failsafe,
                gimbal_pitch_rad=self.camera.gimbal_pitch_rad if self.camera else 0.0,
                images_captured=self.camera.image_index if self.camera else 0)

    @property
    def port(self) -> int:
        """The UDP port the vehicle sends to (the ground station listens there)."""
        return self.link.default_remote[1]
