"""A raw pymavlink ground station on 127.0.0.1 (``RawGcs``), for the tests of the simulator's
MAVLink surface (tests/test_sim_link.py, tests/test_sim_cli.py)."""

from __future__ import annotations

import os
import socket
import time
from collections import deque
from collections.abc import Callable
from typing import Any

os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mavlink2

#: a hang guard on one exchange with the simulator over loopback (wall time), not a bound
ANSWER_GUARD_S = 10.0
#: the ground station's socket buffer (B; the kernel caps it at net.core.rmem_max)
RECV_BUFFER_BYTES = 4 * 1024 * 1024


class RawGcs:
    """A minimal ground station: listens on the vehicle's target port, replies to its source.

    What arrives goes into a backlog in arrival order; ``first`` takes messages from it up to the
    one it waits for, ``recv_until`` until a condition on them holds: waits on what the
    simulator sends, with wall time only as a hang guard (``ANSWER_GUARD_S``)."""

    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        # room for seconds of telemetry: a starved test process drops none (up to rmem_max)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, RECV_BUFFER_BYTES)
        self.sock.bind(("127.0.0.1", port))
        self.sock.settimeout(0.05)
        self.mav = mavlink2.MAVLink(None, srcSystem=245, srcComponent=190)
        self.mav.robust_parsing = True
        self.peer: tuple[str, int] | None = None
        self._backlog: deque[tuple[float, Any]] = deque()

    def _pull(self) -> None:
        """One datagram (or a socket timeout) into the backlog."""
        try:
            data, addr = self.sock.recvfrom(65535)
        except TimeoutError:
            return
        self.peer = addr
        now = time.monotonic()
        self._backlog.extend((now, m) for m in self.mav.parse_buffer(data) or [])

    def recv(self, seconds: float) -> list[tuple[float, Any]]:
        """Everything for ``seconds`` of wall time (to let traffic pass, not to measure it)."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self._pull()
        out = list(self._backlog)
        self._backlog.clear()
        return out

    def recv_until(self, done: Callable[[list[tuple[float, Any]]], bool],
                   guard_s: float = ANSWER_GUARD_S) -> list[tuple[float, Any]]:
        """Messages until ``done(the messages so far)``; ``guard_s`` of wall time is a hang
        guard (an AssertionError), not a bound on anything measured."""
        out: list[tuple[float, Any]] = []
        end = time.monotonic() + guard_s
        while True:
            out.extend(self._backlog)
            self._backlog.clear()
            if done(out):
                return out
            if time.monotonic() > end:
                raise AssertionError(f"not done within {guard_s:.0f} s: {len(out)} messages")
            self._pull()

    def first(self, want: Callable[[Any], bool], what: str,
              guard_s: float = ANSWER_GUARD_S) -> tuple[Any, list[Any]]:
        """The first message ``want`` accepts and the ones before it (taken from the backlog;
        the later ones stay there)."""
        before: list[Any] = []
        end = time.monotonic() + guard_s
        while True:
            while self._backlog:
                _, m = self._backlog.popleft()
                if want(m):
                    return m, before
                before.append(m)
            if time.monotonic() > end:
                raise AssertionError(f"no {what} within {guard_s:.0f} s")
            self._pull()

    def booted(self) -> None:
        """Until the autopilot sends its position (booted, GPS ok; its address learnt)."""
        self.first(lambda m: m.get_type() == "LOCAL_POSITION_NED", "position after boot")

    def send(self, msg: Any) -> None:
        assert self.peer is not None
        self.sock.sendto(msg.pack(self.mav), self.peer)

    def command(self, cmd: int, *p: float, comp: int = 1) -> Any:
        params = [*p] + [0.0] * (7 - len(p))
        self.send(self.mav.command_long_encode(1, comp, cmd, 0, *params))
        ack, _ = self.first(lambda m: m.get_type() == "COMMAND_ACK" and m.command == cmd,
                            f"ACK for command {cmd}")
        return ack

    def ping(self, seq: int) -> list[Any]:
        """PING ``seq`` and what arrived before its answer (the simulator answers in order:
        what a request sent before it would answer has come by then)."""
        self.send(self.mav.ping_encode(123456, seq, 0, 0))
        reply, before = self.first(lambda m: m.get_type() == "PING" and m.seq == seq,
                                   f"PING {seq} answer")
        assert reply.target_system == 245 and reply.time_usec == 123456
        return before

    def close(self) -> None:
        self.sock.close()
