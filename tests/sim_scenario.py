"""One takeoff-hover-land scenario flown over pymavlink against a PX4-compatible autopilot (the
simulated fleet or PX4 SIH), recording what a ground station sees: the phase events and their
times. Used by the fidelity tests (tests/test_sim_fidelity*.py) to compare the simulator with
real PX4.

Times are seconds of the autopilot's own clock (the latest ``time_boot_ms`` it sent, 50 Hz), so
that neither a simulation speed factor nor a loaded machine changes them, relative to the
command that starts the phase; altitudes are metres above home (GLOBAL_POSITION_INT).
"""

from __future__ import annotations

import math
import os
import threading
import time
from dataclasses import dataclass, field
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil

PREARM_BIT = 0x10000000
TAKEOFF_MAIN_SUB = (4, 2)
LOITER_MAIN_SUB = (4, 3)
LAND_MAIN_SUB = (4, 6)


def main_sub(custom_mode: int) -> tuple[int, int]:
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


@dataclass
class Record:
    """What one flight showed; ``events`` are (t_s from the phase command, name) in order."""

    healthy_s: float = math.nan  # first heartbeat -> SYS_STATUS prearm bit set
    healthy_from_start_s: float = math.nan  # autopilot boot (time_boot_ms 0) -> healthy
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


class Gcs:
    """A pymavlink ground station on udpin 127.0.0.1:``port`` with a 1 Hz heartbeat thread."""

    def __init__(self, port: int, heartbeat_s: float = 1.0) -> None:
        self.heartbeat_s = heartbeat_s
        self.m: Any = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=245,
                                                 source_component=190)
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

    def param_set(self, name: str, value: float) -> None:
        with self._lock:
            self.m.mav.param_set_send(self.target, 1, name.encode(), value, 9)


def fly_takeoff_land(port: int, takeoff_alt_m: float, timeout_s: float = 120.0,
                     alt_marks_m: tuple[float, ...] = (5.0,), speed: float = 1.0) -> Record:
    """Wait healthy, set MIS_TAKEOFF_ALT (then 1.5 s for the navigator), arm, take off, hover
    until LOITER and within 0.6 m of the altitude, land and wait until disarmed (+2 s).
    ``speed``: the autopilot's speed factor (the ground heartbeat keeps 1 Hz of its time);
    ``timeout_s`` is ground time.

    Raises TimeoutError naming the step that did not come.
    """
    rec = Record()

    boot_ms = [0]

    def clock() -> float:
        return boot_ms[0] / 1000.0

    with Gcs(port, 1.0 / speed) as g:
        end = time.monotonic() + timeout_s
        first_hb: float | None = None
        t_trace = [0.0]
        state: dict[str, Any] = {"mode": None, "armed": False, "landed": 0, "alt": 0.0,
                                 "prearm": False}

        def pump(until: Any, what: str, events: list[tuple[float, str]] | None = None,
                 t0: float = 0.0) -> None:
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
                        events.append((now - t0, f"mode {ms[0]}/{ms[1]}"))
                    if events is not None and armed != state["armed"]:
                        events.append((now - t0, "armed" if armed else "disarmed"))
                    state["mode"], state["armed"] = ms, armed
                elif typ == "EXTENDED_SYS_STATE":
                    if msg.landed_state != state["landed"]:
                        rec.landed_states.append(msg.landed_state)
                        if events is not None:
                            events.append((now - t0, f"landed_state {msg.landed_state}"))
                    state["landed"] = msg.landed_state
                elif typ == "SYS_STATUS":
                    state["prearm"] = bool(msg.onboard_control_sensors_health & PREARM_BIT)
                elif typ == "GLOBAL_POSITION_INT":
                    state["alt"] = msg.relative_alt / 1000.0
                    if events is not None and len(rec.trace) < 100000:
                        rec.trace.append((now - t_trace[0], state["alt"]))
                    if events is not None:
                        for mark in alt_marks_m:
                            if mark not in rec.alt_reached_s and state["alt"] >= mark - 0.1:
                                rec.alt_reached_s[mark] = now - t0
                elif typ == "COMMAND_ACK":
                    rec.acks[msg.command] = msg.result
                elif typ == "STATUSTEXT":
                    rec.statustexts.append(msg.text)

        pump(lambda: first_hb is not None, "a heartbeat")
        pump(lambda: state["prearm"] and state["landed"] == 1, "healthy (prearm bit)")
        assert first_hb is not None
        rec.healthy_s = clock() - first_hb
        rec.healthy_from_start_s = clock()
        g.param_set("MIS_TAKEOFF_ALT", takeoff_alt_m)
        t_param = clock()
        pump(lambda: clock() - t_param > 1.5, "the navigator's parameter update")
        g.command(400, 1)
        pump(lambda: state["armed"], "armed")
        t0 = clock()
        t_trace[0] = t0
        rec.takeoff_events.append((0.0, "takeoff command"))
        g.command(22)
        pump(lambda: state["mode"] == LOITER_MAIN_SUB and state["alt"] > takeoff_alt_m - 0.6,
             "takeoff to LOITER at the altitude", rec.takeoff_events, t0)
        rec.alt_reached_s[takeoff_alt_m] = clock() - t0
        t1 = clock()
        rec.land_events.append((0.0, "land command"))
        g.command(21)
        pump(lambda: not state["armed"], "landed and disarmed", rec.land_events, t1)
        t2 = clock()
        pump(lambda: clock() - t2 > 2.0 and state["mode"] is not None, "mode after disarm")
        rec.mode_after_disarm = state["mode"]
    return rec
