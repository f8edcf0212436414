"""Processes of the daemon and operator tests: the daemon in a subprocess, and waits on other
processes' exits.

``DaemonProcess`` runs ``python -m daemon.cli -v daemon -c CONFIG`` (this checkout on its
``PYTHONPATH``), output in a log file; ``running_daemon`` is its context manager.

Every wait on a process is woken by its exit, not polled: a pidfd (Linux >= 5.3, ``os.pidfd_open``)
becomes readable when the process terminates. ``wait_child`` waits on a child (then reaps it:
``Popen.wait(timeout)`` itself would poll ``waitpid`` in a sleep loop); ``wait_gone`` on
processes that are not this one's children (a daemon's planning worker); ``ExitWatch`` calls
back from a thread of its own when a process exits, so that a wait on something else (a zenoh
event, a tracker's condition) ends at once when the process it depends on dies.

``live_processes`` and the queries below it read Linux /proc (a zombie counts as gone).
"""

from __future__ import annotations

import contextlib
import math
import os
import select
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[1]
PY = sys.executable
#: hang guard of a daemon's safe shutdown after SIGTERM (it lands what flies), then of a kill
STOP_GUARD_S = 30.0
KILL_GUARD_S = 5.0


def _pidfd(pid: int) -> int | None:
    """A pidfd of ``pid``; None when no such process exists any more (already reaped)."""
    try:
        return os.pidfd_open(pid)
    except ProcessLookupError:
        return None


def wait_gone(pids: Iterable[int], timeout_s: float) -> bool:
    """Until every process of ``pids`` has terminated (True), woken by their pidfds; False
    after ``timeout_s`` (a hang guard) with one still running. They need not be children."""
    fds = [fd for fd in map(_pidfd, pids) if fd is not None]
    try:
        pending = set(fds)
        end = time.monotonic() + timeout_s
        while pending:
            left = end - time.monotonic()
            if left <= 0:
                return False
            pending -= set(select.select(list(pending), [], [], left)[0])
        return True
    finally:
        for fd in fds:
            os.close(fd)


def wait_child(proc: subprocess.Popen[Any], timeout_s: float) -> int | None:
    """Until the child ``proc`` exited: its return code (reaped), woken by its pidfd; None
    after ``timeout_s`` (a hang guard) with it still running."""
    if proc.returncode is not None:
        return proc.returncode
    fd = _pidfd(proc.pid)
    if fd is not None:
        try:
            if not select.select([fd], [], [], max(0.0, timeout_s))[0]:
                return None
        finally:
            os.close(fd)
    return proc.wait()  # exited: reaps at once


class ExitWatch:
    """Calls every ``wake`` (from a thread of its own) once the process ``pid`` has
    terminated; ``exited`` is set first. ``close()`` ends the watch (the thread)."""

    def __init__(self, pid: int, *wakes: Callable[[], None]) -> None:
        self.exited = threading.Event()
        self._wakes = list(wakes)
        self._lock = threading.Lock()
        self._fd = _pidfd(pid)
        self._stop_r, self._stop_w = os.pipe()
        self._thread = threading.Thread(target=self._run, name=f"exit-watch-{pid}", daemon=True)
        self._thread.start()

    def add(self, wake: Callable[[], None]) -> None:
        """Call ``wake`` on the exit too (at once if the process already exited)."""
        with self._lock:
            self._wakes.append(wake)
            gone = self.exited.is_set()
        if gone:
            wake()

    def _run(self) -> None:
        fds = [self._stop_r] if self._fd is None else [self._stop_r, self._fd]
        if self._fd is not None and self._fd not in select.select(fds, [], [])[0]:
            return  # closed
        with self._lock:
            self.exited.set()
            wakes = list(self._wakes)
        for wake in wakes:
            wake()

    def close(self) -> None:
        os.write(self._stop_w, b"x")
        self._thread.join()
        for fd in (self._stop_r, self._stop_w, self._fd):
            if fd is not None:
                os.close(fd)

    def __enter__(self) -> ExitWatch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class DaemonProcess:
    """``reconfleet daemon -c CONFIG`` in a subprocess, output in ``log_path``."""

    def __init__(self, config: Path, log_path: Path, env: dict[str, str] | None = None) -> None:
        self.config = config
        self.log_path = log_path
        self.extra_env = env or {}
        self.proc: subprocess.Popen[bytes] | None = None
        self.started_s = math.inf  # time.monotonic() at start()

    def start(self) -> DaemonProcess:
        env = dict(os.environ)
        env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(REPO / "tests"),
                                             env.get("PYTHONPATH", "")])
        env.pop("NOTIFY_SOCKET", None)
        env.update(self.extra_env)
        self._log = open(self.log_path, "ab")  # noqa: SIM115
        self.started_s = time.monotonic()
        self.proc = subprocess.Popen([PY, "-m", "daemon.cli", "-v", "daemon", "-c",
                                      str(self.config)], cwd=self.config.parent, env=env,
                                     stdout=self._log, stderr=subprocess.STDOUT)
        return self

    @property
    def pid(self) -> int:
        assert self.proc is not None, "the daemon was not started"
        return self.proc.pid

    def signal(self, sig: int) -> None:
        assert self.proc is not None
        self.proc.send_signal(sig)

    def wait(self, timeout_s: float) -> int:
        """The daemon's exit code, once it exited (woken by its exit); TimeoutExpired after
        ``timeout_s``."""
        assert self.proc is not None
        code = wait_child(self.proc, timeout_s)
        if code is None:
            raise subprocess.TimeoutExpired(self.proc.args, timeout_s)
        return code

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            if wait_child(self.proc, STOP_GUARD_S) is None:
                self.proc.kill()
                wait_child(self.proc, KILL_GUARD_S)
        with contextlib.suppress(Exception):
            self._log.close()

    def output(self) -> str:
        return self.log_path.read_text(errors="replace")


@contextlib.contextmanager
def running_daemon(config: Path, log_path: Path,
                   env: dict[str, str] | None = None) -> Iterator[DaemonProcess]:
    d = DaemonProcess(config, log_path, env).start()
    try:
        yield d
    finally:
        d.stop()


def live_processes() -> Iterator[tuple[int, list[str], str]]:
    """(pid, /proc stat fields after the command name, command line) of every process that is
    not a zombie (Linux /proc). Fields: [state, ppid, pgrp, ...]."""
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        fields = stat[stat.rindex(")") + 2:].split()
        if fields and fields[0] != "Z":
            yield int(d.name), fields, cmd


def children_of(pid: int) -> list[int]:
    """Child process ids of ``pid`` (live ones)."""
    return [p for p, fields, _ in live_processes() if int(fields[1]) == pid]


def processes_mentioning(text: str) -> list[int]:
    """Pids of live processes whose command line contains ``text``."""
    return [p for p, _, cmd in live_processes() if text in cmd]


def processes_in_group(pgid: int) -> list[int]:
    """Pids of live processes in process group ``pgid``."""
    return [p for p, fields, _ in live_processes() if int(fields[2]) == pgid]
