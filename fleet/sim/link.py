"""MAVLink 2 over UDP on 127.0.0.1 for one simulated vehicle (pymavlink, dialect common).

Like PX4 SITL's API link: bound on 127.0.0.1 (an ephemeral port unless one is given), sending to
127.0.0.1:(base_port + instance) until a ground station's packet arrives, then to wherever the
ground station's packets come from. A link drop stops both directions (received datagrams are
read and discarded, as if the radio were off).
"""

from __future__ import annotations

import logging
import os
import socket

os.environ.setdefault("MAVLINK20", "1")

from pymavlink.dialects.v20 import common as mavlink2

log = logging.getLogger(__name__)

LOOPBACK = "127.0.0.1"
MAX_DATAGRAM = 65535


class UdpLink:
    """Non-blocking UDP endpoint plus one MAVLink encoder per local component."""

    def __init__(self, system_id: int, target_port: int, bind_port: int = 0) -> None:
        self.system_id = system_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.sock.bind((LOOPBACK, bind_port))
        except OSError:
            if bind_port == 0:
                raise
            log.warning("sysid %d: port %d busy, binding an ephemeral port", system_id, bind_port)
            self.sock.bind((LOOPBACK, 0))
        self.sock.setblocking(False)
        self.local_port: int = self.sock.getsockname()[1]
        self.default_remote = (LOOPBACK, target_port)
        self.remote: tuple[str, int] = self.default_remote
        self.dropped = False
        self._parser = mavlink2.MAVLink(None, srcSystem=system_id, srcComponent=1)
        self._parser.robust_parsing = True
        self._encoders: dict[int, mavlink2.MAVLink] = {}
        self.sent = 0
        self.received = 0

    def encoder(self, component_id: int) -> mavlink2.MAVLink:
        enc = self._encoders.get(component_id)
        if enc is None:
            enc = mavlink2.MAVLink(None, srcSystem=self.system_id, srcComponent=component_id)
            self._encoders[component_id] = enc
        return enc

    def send(self, msg: mavlink2.MAVLink_message, component_id: int = 1) -> None:
        if self.dropped:
            return
        buf = msg.pack(self.encoder(component_id))
        try:
            self.sock.sendto(buf, self.remote)
            self.sent += 1
        except OSError as err:  # nobody listening yet: ICMP port unreachable, etc.
            log.debug("sysid %d: send failed: %s", self.system_id, err)

    def receive(self) -> list[mavlink2.MAVLink_message]:
        """All messages waiting on the socket (none while the link is dropped)."""
        out: list[mavlink2.MAVLink_message] = []
        while True:
            try:
                data, addr = self.sock.recvfrom(MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError as err:  # e.g. ECONNREFUSED reported for an earlier send
                log.debug("sysid %d: receive error: %s", self.system_id, err)
                continue
            if self.dropped:
                continue
            if addr[0] != LOOPBACK:
                continue
            try:
                msgs = self._parser.parse_buffer(data) or []
            except mavlink2.MAVError as err:
                log.debug("sysid %d: bad packet: %s", self.system_id, err)
                msgs = []
            self._reset_parser()  # a datagram holds whole packets: never carry garbage over
            for m in msgs:
                if m.get_type() == "BAD_DATA":
                    continue
                if m.get_srcSystem() != self.system_id:
                    self.remote = (addr[0], addr[1])
                out.append(m)
                self.received += 1
        return out

    def _reset_parser(self) -> None:
        p = self._parser
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink2.HEADER_LEN_V1 + 2
        p.have_prefix_error = False

    def fileno(self) -> int:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()
