"""One takeoff-hover-land scenario flown over pymavlink against a PX4-compatible autopilot (the
simulated fleet or PX4 SIH), recording what a ground station sees: the phase events and their
times. Used by the fidelity tests (tests/test_sim_fidelity*.py) to compare the simulator with
real PX4.

Times are seconds of the autopilot's own clock (the latest ``time_boot_ms`` it sent, 50 Hz), so
that neither a simulation speed factor nor a loaded machine changes them, relative to the
command that starts the phase; altitudes are metres above home (GLOBAL_POSITION_INT). What the
ground sends is timed by the autopilot's answer to it (``ActedAt``), not by the latest time the
ground had read when it sent it: a ground behind on reading (a loaded machine) would add its
backlog to every duration measured from a command.
"""

from __future__ import annotations

import math
import os
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

from fleet.sim import int_to_wire_float

PREARM_BIT = 0x10000000
TAKEOFF_MAIN_SUB = (4, 2)
LOITER_MAIN_SUB = (4, 3)
LAND_MAIN_SUB = (4, 6)
#: read right behind a setpoint: the autopilot's answer times the setpoint (``ActedAt``)
PROBE_PARAM = "MIS_TAKEOFF_ALT"


def main_sub(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


@dataclass
class Record:
    """What one flight showed; ``events`` are (t_s from the phase command, name) in order."""

    healthy_s: float = math.nan  # first heartbeat -> SYS_STATUS prearm bit set
    healthy_from_start_s: float = math.nan  # autopilot boot (time_boot_ms 0) -> healthy
    healthy_wall_s: float = math.nan  # ground seconds from ``started_s`` to healthy
    takeoff_events: list[tuple[float, str]] = field(default_factory=list)
    land_events: list[tuple[float, str]] = field(default_factory=list)
    landed_states: list[int] = field(default_factory=list)
    mode_after_disarm: tuple[int, int] | None = None
    statustexts: list[str] = field(default_factory=list)
    alt_reached_s: dict[float, float] = field(default_factory=dict)  # altitude m -> t_s
    trace: list[tuple[float, float]] = field(default_factory=list)  # (t_s from takeoff, alt_m)
    heartbeats_s: list[float] = field(default_factory=list)  # autopilot heartbeats, t_s
    acks: dict[int, int] = field(default_factory=dict)  # command -> MAV_RESULT

    def t(self, events: list[tuple[float, str]], name: str) -> float:
        for t, n in events:
            if n == name:
                return t
        return math.nan

    def names(self, events: list[tuple[float, str]]) -> list[str]:
        return [n for _, n in events]


class ActedAt:
    """When the autopilot acted on what the ground sent, on the autopilot's clock: the
    ``time_boot_ms`` of the first ATTITUDE that follows the answer to it (a COMMAND_ACK, a
    PARAM_VALUE) in the autopilot's stream. The stream's order does not change with how late
    the ground reads it; the latest time the ground has read when it sends does (by its receive
    backlog: seconds on a loaded machine)."""

    def __init__(self) -> None:
        self.times_s: dict[object, float] = {}
        self._answered: list[object] = []

    def answered(self, key: object) -> None:
        """The answer for ``key`` (e.g. ``("ack", 22)``) was read; the first only counts."""
        if key not in self.times_s and key not in self._answered:
            self._answered.append(key)

    def attitude(self, t_s: float) -> None:
        """An ATTITUDE of the autopilot at ``t_s`` was read."""
        for key in self._answered:
            self.times_s[key] = t_s
        self._answered.clear()

    def at(self, key: object) -> float:
        if key not in self.times_s:
            raise TimeoutError(f"no answer (and ATTITUDE after it) to {key}")
        return self.times_s[key]

    def forget(self, key: object) -> None:
        """Time the next answer for ``key`` (the same command sent again)."""
        self.times_s.pop(key, None)
        if key in self._answered:
            self._answered.remove(key)


def since(events: list[tuple[float, str]], t0_s: float) -> list[tuple[float, str]]:
    """``events`` stamped in autopilot time, relative to ``t0_s``."""
    return [(t - t0_s, n) for t, n in events]


class Gcs:
    """A pymavlink ground station on udpin 127.0.0.1:``port`` with a 1 Hz heartbeat thread."""

    def __init__(self, port: int, heartbeat_s: float = 1.0) -> None:
        self.heartbeat_s = heartbeat_s
        self.m: Any = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                                 source_component=190)
        # a large receive buffer: a ground process behind on parsing loses nothing (the
        # autopilot-time stamps stay exact however late the messages are read)
        self.m.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 23)
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._hb = threading.Thread(target=self._beat, daemon=True)
        self.target = 0

    def _beat(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                self.m.mav.heartbeat_send(6, 8, 0, 0, 0)
            self._stop.wait(self.heartbeat_s)

    def __enter__(self) -> Gcs:
        self._hb.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._hb.join(2.0)
        self.m.close()

    def recv(self, timeout_s: float = 0.2) -> Any:
        return self.m.recv_match(blocking=True, timeout=timeout_s)

    def command(self, cmd: int, *params: float) -> None:
        p = list(params) + [math.nan] * (7 - len(params))
        with self._lock:
            self.m.mav.command_long_send(self.target, 1, cmd, 0, *p)

    def param_set(self, name: str, value: float, is_int: bool = False) -> None:
        """PARAM_SET; an int travels bytewise in the float, as PX4 expects."""
        wire, ptype = (int_to_wire_float(int(value)), 6) if is_int else (value, 9)
        with self._lock:
            self.m.mav.param_set_send(self.target, 1, name.encode(), wire, ptype)


def fly_takeoff_land(port: int, takeoff_alt_m: float, timeout_s: float = 120.0,
                     alt_marks_m: tuple[float, ...] = (5.0,), speed: float = 1.0,
                     started_s: float | None = None) -> Record:
    """Wait healthy, set MIS_TAKEOFF_ALT (then 1.5 s for the navigator), arm, take off, hover
    until LOITER and within 0.6 m of the altitude, land and wait until disarmed (+2 s).
    ``speed``: the autopilot's speed factor (the ground heartbeat keeps 1 Hz of its time);
    ``timeout_s`` is ground time; ``started_s``: ``time.monotonic()`` at the autopilot's start.

    Raises TimeoutError naming the step that did not come.
    """
    rec = Record()
    acted = ActedAt()
    boot_ms = [0]

    def clock() -> float:
        return boot_ms[0] / 1000.0

    with Gcs(port, 1.0 / speed) as g:
        end = time.monotonic() + timeout_s
        first_hb: float | None = None
        state: dict[str, Any] = {"mode": None, "armed": False, "landed": 0, "alt": 0.0,
                                 "prearm": False}

        def pump(until: Any, what: str, events: list[tuple[float, str]] | None = None) -> None:
            """Read until ``until()``; ``events``: record the phase's events (autopilot time)."""
            nonlocal first_hb
            while not until():
                if time.monotonic() > end:
                    raise TimeoutError(f"{what} did not happen (state {state})")
                msg = g.recv()
                if msg is None:
                    continue
                typ = msg.get_type()
                if msg.get_srcSystem() in (0, 245) or msg.get_srcComponent() != 1:
                    continue  # not the autopilot (its camera and gimbal have their own)
                if typ == "ATTITUDE":
                    boot_ms[0] = max(boot_ms[0], msg.time_boot_ms)
                    acted.attitude(clock())
                if boot_ms[0] == 0:
                    continue  # no autopilot time yet
                now = clock()
                if typ == "HEARTBEAT" and msg.type != 6:
                    rec.heartbeats_s.append(now)
                    if first_hb is None:
                        first_hb = now
                        g.target = msg.get_srcSystem()
                    ms = main_sub(msg.custom_mode)
                    armed = bool(msg.base_mode & 0x80)
                    if events is not None and ms != state["mode"]:
                        events.append((now, f"mode {ms[0]}/{ms[1]}"))
                    if events is not None and armed != state["armed"]:
                        events.append((now, "armed" if armed else "disarmed"))
                    state["mode"], state["armed"] = ms, armed
                elif typ == "EXTENDED_SYS_STATE":
                    if msg.landed_state != state["landed"]:
                        rec.landed_states.append(msg.landed_state)
                        if events is not None:
                            events.append((now, f"landed_state {msg.landed_state}"))
                    state["landed"] = msg.landed_state
                elif typ == "SYS_STATUS":
                    state["prearm"] = bool(msg.onboard_control_sensors_health & PREARM_BIT)
                elif typ == "GLOBAL_POSITION_INT":
                    state["alt"] = msg.relative_alt / 1000.0
                    if events is not None and len(rec.trace) < 100000:
                        rec.trace.append((now, state["alt"]))
                    if events is not None:
                        for mark in alt_marks_m:
                            if mark not in rec.alt_reached_s and state["alt"] >= mark - 0.1:
                                rec.alt_reached_s[mark] = now
                elif typ == "COMMAND_ACK":
                    rec.acks[msg.command] = msg.result
                    acted.answered(("ack", msg.command))
                elif typ == "STATUSTEXT":
                    rec.statustexts.append(msg.text)

        pump(lambda: first_hb is not None, "a heartbeat")
        pump(lambda: state["prearm"] and state["landed"] == 1, "healthy (prearm bit)")
        assert first_hb is not None
        rec.healthy_s = clock() - first_hb
        rec.healthy_from_start_s = clock()
        if started_s is not None:
            rec.healthy_wall_s = time.monotonic() - started_s
        g.param_set("MIS_TAKEOFF_ALT", takeoff_alt_m)
        t_param = clock()
        pump(lambda: clock() - t_param > 1.5, "the navigator's parameter update")
        g.command(400, 1)
        pump(lambda: state["armed"], "armed")
        takeoff: list[tuple[float, str]] = []
        g.command(22)
        pump(lambda: state["mode"] == LOITER_MAIN_SUB and state["alt"] > takeoff_alt_m - 0.6
             and state["landed"] == 2, "takeoff to LOITER at the altitude", takeoff)
        t0 = acted.at(("ack", 22))  # the takeoff command's time: its ACK in the stream
        rec.alt_reached_s[takeoff_alt_m] = clock()
        rec.alt_reached_s = {m: t - t0 for m, t in rec.alt_reached_s.items()}
        rec.takeoff_events = [(0.0, "takeoff command"), *since(takeoff, t0)]
        land: list[tuple[float, str]] = []
        g.command(21)
        pump(lambda: not state["armed"], "landed and disarmed", land)
        rec.land_events = [(0.0, "land command"), *since(land, acted.at(("ack", 21)))]
        rec.trace = [(t - t0, alt_m) for t, alt_m in rec.trace]
        t2 = clock()
        pump(lambda: clock() - t2 > 2.0 and state["mode"] is not None, "mode after disarm")
        rec.mode_after_disarm = state["mode"]
    return rec


@dataclass
class OffboardRecord:
    """What the offboard scenario showed (autopilot seconds)."""

    takeoff_text: str = ""  # the "Using ... takeoff altitude" STATUSTEXT
    loss_to_failsafe_s: float = math.nan  # last setpoint -> "Failsafe activated" STATUSTEXT
    failsafe_mode: tuple[int, int] | None = None
    resume_to_offboard_s: float = math.nan  # first resumed setpoint -> OFFBOARD heartbeat
    mode_after_disarm: tuple[int, int] | None = None
    system_status_after_disarm: int = -1
    arm_in_offboard_result: int = -1  # ACK of an arm while OFFBOARD, disarmed, no setpoints
    offboard_disarmed_result: int = -1  # ACK of DO_SET_MODE OFFBOARD while disarmed
    arm_after_hold_result: int = -1


def fly_offboard_loss_land(port: int, timeout_s: float = 150.0,
                           speed: float = 1.0) -> OffboardRecord:
    """Preflight-like parameter write then MIS_TAKEOFF_ALT 0.2 s later and an immediate
    takeoff; hold position in OFFBOARD; stop the setpoints for 2 s (offboard loss, default
    COM_OBL_RC_ACT); resume; LAND without setpoints; then try to arm in the mode it is left in,
    switch to Hold and arm again (then disarm)."""
    out = OffboardRecord()
    acted = ActedAt()
    boot_ms = [0]
    st: dict[str, Any] = {"mode": None, "armed": False, "landed": 0, "prearm": False,
                          "status": -1, "z": 0.0, "ack": {}, "texts": []}

    def clock() -> float:
        return boot_ms[0] / 1000.0

    with Gcs(port, 1.0 / speed) as g:
        end = time.monotonic() + timeout_s
        stream: dict[str, Any] = {"on": False, "next": 0.0}

        def send_setpoint() -> None:
            stream["next"] = time.monotonic() + 0.05 / speed
            with g._lock:
                g.m.mav.set_position_target_local_ned_send(
                    0, g.target, 1, 1, 0x0DF8, 0.0, 0.0, st["hold_z"], 0, 0, 0, 0, 0, 0, 0, 0)

        def pump(until: Any, what: str) -> None:
            while not until():
                if time.monotonic() > end:
                    raise TimeoutError(f"{what} did not happen (state {st})")
                if stream["on"] and time.monotonic() >= stream["next"]:
                    send_setpoint()
                msg = g.recv(0.02)
                if msg is None or msg.get_srcSystem() in (0, 245) or \
                        msg.get_srcComponent() != 1:
                    continue
                typ = msg.get_type()
                if typ == "ATTITUDE":
                    boot_ms[0] = max(boot_ms[0], msg.time_boot_ms)
                    acted.attitude(clock())
                if boot_ms[0] == 0:
                    continue
                if typ == "HEARTBEAT":
                    g.target = msg.get_srcSystem()
                    st["mode"] = main_sub(msg.custom_mode)
                    st["armed"] = bool(msg.base_mode & 0x80)
                    st["status"] = msg.system_status
                elif typ == "EXTENDED_SYS_STATE":
                    st["landed"] = msg.landed_state
                elif typ == "SYS_STATUS":
                    st["prearm"] = bool(msg.onboard_control_sensors_health & PREARM_BIT)
                elif typ == "LOCAL_POSITION_NED":
                    st["z"] = msg.z
                elif typ == "COMMAND_ACK":
                    st["ack"][msg.command] = msg.result
                elif typ == "PARAM_VALUE":
                    acted.answered(("param", msg.param_id))
                elif typ == "STATUSTEXT":
                    st["texts"].append((clock(), msg.text.strip()))

        def setpoint_at(stream_on: bool) -> float:
            """Send a setpoint and a PARAM_REQUEST_READ right behind it, and leave the stream
            ``stream_on``; the setpoint's autopilot time is that of the read's answer."""
            probe = ("param", PROBE_PARAM)
            acted.forget(probe)
            send_setpoint()
            with g._lock:
                g.m.mav.param_request_read_send(g.target, 1, PROBE_PARAM.encode(), -1)
            stream["on"] = stream_on
            pump(lambda: probe in acted.times_s, f"the answer to reading {PROBE_PARAM}")
            return acted.at(probe)

        def command(cmd: int, *p: float) -> int:
            st["ack"].pop(cmd, None)
            g.command(cmd, *p)
            pump(lambda: cmd in st["ack"], f"ACK of {cmd}")
            return int(st["ack"][cmd])

        def wall_wait(seconds: float) -> None:
            t = time.monotonic()
            pump(lambda: time.monotonic() - t >= seconds / speed, f"{seconds} s")

        def wait(seconds: float) -> None:
            t = clock()
            pump(lambda: clock() - t >= seconds, f"{seconds} s")

        pump(lambda: st["prearm"] and st["landed"] == 1 and st["mode"] is not None, "healthy")
        # like the preflight's failsafe writes (changes: PX4 notifies only changes), ~0.1 s of
        # autopilot time apart (ground time / speed: a receive backlog does not stretch them)
        g.param_set("COM_RCL_EXCEPT", 4, is_int=True)
        wall_wait(0.1)
        g.param_set("NAV_DLL_ACT", 1, is_int=True)
        wall_wait(0.1)
        g.param_set("MIS_TAKEOFF_ALT", 4.0)
        wall_wait(0.05)
        st["ack"].clear()
        g.command(400, 1)
        g.command(22)
        pump(lambda: 400 in st["ack"] and 22 in st["ack"], "ACKs of arm and takeoff")
        assert st["ack"][400] == 0 and st["ack"][22] == 0
        pump(lambda: st["mode"] == LOITER_MAIN_SUB and st["landed"] == 2, "takeoff done")
        out.takeoff_text = next((t for _, t in st["texts"] if "takeoff altitude" in t), "")
        wait(1.0)
        st["hold_z"] = st["z"]
        stream["on"] = True
        wait(1.5)
        assert command(176, 129, 6, 0) == 0
        pump(lambda: st["mode"] == (6, 0), "OFFBOARD")
        wait(1.0)
        stream["on"] = False
        last = setpoint_at(stream_on=False)  # the last setpoint
        pump(lambda: any(t > last and t_.startswith("Failsafe activated")
                         for t, t_ in st["texts"]), "the offboard-loss failsafe")
        out.loss_to_failsafe_s = min(t for t, t_ in st["texts"]
                                     if t > last and t_.startswith("Failsafe activated")) - last
        pump(lambda: st["mode"] != (6, 0), "the failsafe mode")
        out.failsafe_mode = st["mode"]
        wait(1.0)
        t_resume = setpoint_at(stream_on=True)  # the first resumed setpoint
        pump(lambda: st["mode"] == (6, 0), "OFFBOARD after the resume")
        out.resume_to_offboard_s = clock() - t_resume
        wait(1.0)
        stream["on"] = False
        assert command(21) == 0
        pump(lambda: not st["armed"] and st["landed"] == 1, "landed and disarmed")
        wait(2.5)
        out.mode_after_disarm = st["mode"]
        out.system_status_after_disarm = st["status"]
        out.arm_in_offboard_result = command(400, 1)
        if out.arm_in_offboard_result == 0:
            command(400, 0)
        out.offboard_disarmed_result = command(176, 1, 6, 0)  # again: accepted while disarmed
        assert command(176, 1, 4, 3) == 0  # Hold
        pump(lambda: st["mode"] == LOITER_MAIN_SUB, "Hold")
        out.arm_after_hold_result = command(400, 1)
        wait(0.5)
        command(400, 0)
    return out
