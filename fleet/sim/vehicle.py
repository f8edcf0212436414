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
from collections.abc import Callable
from typing import Any

from fleet.params import SimParams
from fleet.sim import offboard, px4
from fleet.sim.camera import CAMERA_COMPONENT_ID, GIMBAL_COMPONENT_ID, SimCamera
from fleet.sim.link import UdpLink, mavlink2
from fleet.sim.px4 import RESULT_ACCEPTED, RESULT_DENIED, RESULT_UNSUPPORTED, Px4Mode
from fleet.sim.telemetry import Telemetry
from fleet.sim.vehicle_core import SimVehicleSpec, VehicleCore

log = logging.getLogger(__name__)

FORCE_MAGIC = 21196


def _int(x: float, default: int = 0) -> int:
    """A command parameter as an int (NaN and infinities give ``default``)."""
    return int(x) if math.isfinite(x) else default


class SimVehicle(VehicleCore):
    """One simulated vehicle on its UDP link (see the module docstring)."""

    def __init__(self, spec: SimVehicleSpec, instance: int, base_port: int, seed: int,
                 params: SimParams, bind_port: int = 0) -> None:
        super().__init__(spec, seed, params)
        target = spec.target_port if spec.target_port is not None else base_port + instance
        self.link = UdpLink(spec.system_id, target, bind_port)
        self._enc = self.link.encoder(1)
        self.telemetry = Telemetry(self.ap, self.geo, lambda m: self.link.send(m, 1), self._enc)
        self.camera = (SimCamera(self.ap, self.geo, self.telemetry, self.link)
                       if spec.has_camera else None)
        self._sent_boot = False
        self.errors: list[BaseException] = []  # unexpected errors while handling messages
        self._handlers: dict[str, Callable[[Any], None]] = {
            "HEARTBEAT": self._on_heartbeat, "COMMAND_LONG": self._on_command,
            "COMMAND_INT": self._on_command, "PARAM_REQUEST_READ": self._on_param_read,
            "PARAM_REQUEST_LIST": self._on_param_list, "PARAM_SET": self._on_param_set,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_setpoint, "PING": self._on_ping,
            "SET_POSITION_TARGET_GLOBAL_INT": self._on_global_setpoint,
        }

    # ------------------------------------------------------------------ the link's part
    def link_is_up(self) -> bool:
        return not self.link.dropped

    def set_link_up(self, up: bool) -> None:
        self.link.dropped = not up

    def camera_state(self) -> tuple[float, int]:
        cam = self.camera
        return (cam.gimbal_pitch_rad, cam.image_index) if cam is not None else (0.0, 0)

    def on_stepped(self) -> None:
        """Nothing to do: the telemetry reads home from the autopilot when it sends it."""

    # ------------------------------------------------------------------ loop hooks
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
            while self.texts:
                sev, text = self.texts.pop(0)
                self.link.send(self._enc.statustext_encode(sev, text.encode()[:50]))

    def close(self) -> None:
        self.link.close()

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

    @property
    def port(self) -> int:
        """The UDP port the vehicle sends to (the ground station listens there)."""
        return self.link.default_remote[1]
