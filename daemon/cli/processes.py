"""Local processes and ports: what the demo (and the tests) use to run the daemon beside a
simulated fleet on one machine. Free loopback ports, ``DaemonProcess`` (``reconfleet daemon`` in
its own process group, which on Linux gets SIGTERM when its parent dies; ``wait_exit`` is woken by
its exit) and atomic YAML writes. Files another process writes are awaited with
``daemon.cli.file_events.FileEvents`` (inotify)."""

from __future__ import annotations

import contextlib
import itertools
import logging
import os
import select
import signal
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import yaml

from daemon.errors import DaemonError
from planner import atomic

log = logging.getLogger(__name__)


def free_tcp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


#: UDP ports handed out for simulated vehicles: below Linux's ephemeral range (32768-60999), so
#: a port found free cannot be taken between the check and the vehicle's bind by some other
#: socket's automatic port (MAVSDK, zenoh, PX4 all open such sockets), and above PX4's own
#: fixed ports (13030-19549 for instances 0-99: tests/px4_helpers.px4_sitl_fixed_ports) and the
#: tests' own allocator (tests/sim_helpers.py, 20000-29000)
UDP_RANGE = (29000, 32700)
_calls = itertools.count()


def free_udp_base(n: int) -> int:
    """A base port with n consecutive free UDP ports on 127.0.0.1, in ``UDP_RANGE``; the scan
    starts at an offset from this process id, so parallel processes start apart."""
    lo, hi = UDP_RANGE
    span = (hi - lo) // 16
    start = (os.getpid() * 7919 + 5 * next(_calls)) % span  # successive calls differ
    for k in range(span):
        base = lo + ((start + k) % span) * 16
        if base + n > hi:
            continue
        socks: list[socket.socket] = []
        try:
            for i in range(n):
                u = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                socks.append(u)
                u.bind(("127.0.0.1", base + i))
            return base
        except OSError:
            continue
        finally:
            for u in socks:
                u.close()
    raise DaemonError("no free range of UDP ports on 127.0.0.1")


def _pdeathsig() -> None:  # pragma: no cover - runs in the child before exec
    """Linux: the daemon gets SIGTERM (and lands the fleet) if the demo process dies."""
    with contextlib.suppress(Exception):
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, int(signal.SIGTERM))  # PR_SET_PDEATHSIG


class DaemonProcess:
    """``reconfleet daemon -c CONFIG`` in its own process group; output to ``log_path``."""

    def __init__(self, config: Path, log_path: Path) -> None:
        self.config = config
        self.log_path = log_path
        self.proc: subprocess.Popen[bytes] | None = None
        self.terms_sent = 0

    def start(self) -> DaemonProcess:
        env = dict(os.environ)
        env.pop("NOTIFY_SOCKET", None)
        with open(self.log_path, "ab") as logf:
            self.proc = subprocess.Popen(
                [sys.executable, "-m", "daemon.cli", "-v", "daemon", "-c", str(self.config)],
                cwd=str(self.config.parent), env=env, stdin=subprocess.DEVNULL, stdout=logf,
                stderr=subprocess.STDOUT, start_new_session=True,
                preexec_fn=_pdeathsig if sys.platform.startswith("linux") else None)
        log.info("daemon started, pid %d, log %s", self.proc.pid, self.log_path)
        return self

    @property
    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def wait_exit(self, timeout_s: float) -> bool:
        """Until the daemon exited (True) or ``timeout_s`` passed (False): woken by a pidfd of
        the process (Linux >= 5.3; elsewhere ``Popen.wait``). A signal handler's exception
        (KeyboardInterrupt) ends the wait."""
        if self.proc is None:
            return True
        try:
            fd = os.pidfd_open(self.proc.pid)
        except (AttributeError, OSError):  # no pidfds, or already reaped
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.proc.wait(max(0.0, timeout_s))
            return not self.running
        try:
            select.select([fd], [], [], max(0.0, timeout_s))
        finally:
            os.close(fd)
        return not self.running

    def terminate(self) -> None:
        """SIGTERM to the daemon (the first: safe shutdown; the second: land now)."""
        if self.running:
            assert self.proc is not None
            self.terms_sent += 1
            with contextlib.suppress(ProcessLookupError):
                self.proc.send_signal(signal.SIGTERM)

    def kill_group(self) -> None:
        """SIGKILL to the daemon's process group (the daemon and its planning worker)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)
        with contextlib.suppress(Exception):
            self.proc.wait(5)

    def reap_group(self) -> None:
        """After the daemon exited: make sure nothing of its group is left (planning worker)."""
        if self.proc is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self.proc.pid, signal.SIGKILL)

    def tail(self, n: int = 15) -> str:
        try:
            lines = self.log_path.read_text(errors="replace").splitlines()
        except OSError:
            return ""
        return "\n".join(lines[-n:])


def write_yaml(path: Path, data: dict[str, Any]) -> None:
    atomic.write_text(path, yaml.safe_dump(data, sort_keys=False))
