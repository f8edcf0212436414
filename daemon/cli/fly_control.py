"""Operator control of a running ``reconfleet fly``: keys on its terminal and a control socket.

Commands (a key, or a word on a line): ``p`` pause (the mission clock ramps down, vehicles hold
their path), ``r`` resume (after a pause, a Hold, a dead-man stall or a link-loss pause, once its
cause cleared), ``h`` hold (pause, then PX4 Hold), ``a`` abort (Hold, then the planned return
legs, then land), ``t`` return (the planned return legs, then land), ``l`` land (every vehicle
where it is), ``s`` status (one JSON line), ``?`` help. Before take-off ``a`` / ``l`` stop the
run (nothing is armed); during the take-off ``p`` / ``h`` are refused (land or abort).

- Terminal: when stdin is the controlling terminal and ``fly`` runs in the foreground, single
  keys act at once (cbreak mode, restored on exit); from a pipe, one command per line; stdin
  from /dev/null or a file is ignored.
- Control socket: a Unix stream socket (default ``control.sock`` in the mission directory);
  each line is a command, each reply one line starting ``ok`` or ``error``.
  ``echo resume | socat - UNIX-CONNECT:missions/<id>/control.sock`` or ``nc -U``.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import os
import stat
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from fleet import FleetError, MissionHandle
from fleet.mission import TAKEOFF_REFUSAL

log = logging.getLogger(__name__)

KEYS = {"p": "pause", "r": "resume", "h": "hold", "a": "abort", "t": "return", "l": "land",
        "s": "status", "?": "help"}
VERBS = frozenset(KEYS.values())
HELP = ("keys: p pause, r resume, h hold, a abort (planned return + land), t return, "
        "l land, s status, Ctrl-C hold then land")
NOT_FLYING = ("idle", "connecting", "preflight")
MAX_SOCKET_PATH = 100  # AF_UNIX sun_path is 108 bytes on Linux


def parse(text: str) -> str | None:
    """A verb from a key or a word (case-insensitive), None when unknown or empty."""
    w = text.strip().lower()
    if not w:
        return None
    return KEYS.get(w, w if w in VERBS else None)


def status(m: MissionHandle) -> dict[str, Any]:
    snap = m.fleet_snapshot()
    return {"phase": snap.phase.value, "mission_time_s": round(snap.mission_time_s, 2),
            "duration_s": round(snap.duration_s, 2),
            "captures": [snap.captures_taken, snap.captures_planned],
            "blocking": list(snap.blocking),  # what a resume would be refused for
            "vehicles": {vid: {"flight_mode": v.flight_mode, "armed": v.armed,
                               "in_air": v.in_air, "link_ok": v.link_ok}
                         for vid, v in snap.vehicles.items()}}


class FlyControl:
    """Runs operator commands on ``mission``; ``stop_before_takeoff`` ends an unarmed run."""

    def __init__(self, mission: MissionHandle, stop_before_takeoff: Callable[[], None]) -> None:
        self.m = mission
        self.stop_before_takeoff = stop_before_takeoff
        self._server: asyncio.AbstractServer | None = None
        self.socket_path: Path | None = None
        self._tty_fd: int | None = None
        self._tty_saved: Any = None
        self._stdin_fd: int | None = None
        self._stdin_buf = ""
        self._tasks: set[asyncio.Task[None]] = set()

    async def run(self, verb: str) -> str:
        """Execute one command; the reply line (``ok ...`` / ``error ...``)."""
        m = self.m
        try:
            if verb == "help":
                return "ok " + HELP
            if verb == "status":
                return "ok " + json.dumps(status(m))
            if m.phase in NOT_FLYING:
                if verb in ("abort", "land"):
                    self.stop_before_takeoff()
                    return "ok stopping before take-off"
                return f"error nothing to {verb} in phase {m.phase}"
            if verb == "pause":
                if m.phase == "takeoff":  # no mission clock to stop yet (m.pause: nothing)
                    return "error " + TAKEOFF_REFUSAL.format(what="pause")
                m.pause("operator")
            elif verb == "resume":
                m.resume()
            elif verb == "hold":
                await m.hold("operator")
            elif verb == "abort":
                await m.abort()
            elif verb == "return":
                await m.return_home()
            elif verb == "land":
                await m.land()
            else:
                return f"error unknown command {verb!r} ({HELP})"
        except FleetError as err:
            return f"error {err}"
        log.warning("operator command %s (phase now %s)", verb, m.phase)
        return f"ok {verb} (phase {m.phase})"

    # --- control socket ------------------------------------------------------------------
    async def start_socket(self, path: Path) -> Path:
        if len(str(path)) > MAX_SOCKET_PATH:
            short = Path("/tmp") / f"reconfleet-fly-{os.getpid()}.sock"
            log.warning("control socket path too long for AF_UNIX (%s); using %s", path, short)
            path = short
        with contextlib.suppress(FileNotFoundError):
            path.unlink()
        self._server = await asyncio.start_unix_server(self._client, path=str(path))
        os.chmod(path, 0o600)  # the operator's own user only
        self.socket_path = path
        return path

    async def _client(self, reader: asyncio.StreamReader, writer: asyncio.StreamWriter) -> None:
        try:
            while line := await reader.readline():
                verb = parse(line.decode(errors="replace"))
                reply = await self.run(verb) if verb else \
                    f"error unknown command ({HELP})"
                writer.write((reply + "\n").encode())
                await writer.drain()
        except (ConnectionError, asyncio.IncompleteReadError):
            pass
        finally:
            writer.close()
            with contextlib.suppress(Exception):
                await writer.wait_closed()

    # --- terminal ------------------------------------------------------------------------
    def start_terminal(self) -> None:
        """Read commands from stdin (single keys on a foreground terminal, else lines)."""
        loop = asyncio.get_running_loop()
        try:
            fd = sys.stdin.fileno()
        except (AttributeError, ValueError, OSError):
            return
        if os.isatty(fd):
            try:
                if os.tcgetpgrp(fd) != os.getpgrp():
                    return  # in the background: the terminal is not ours
                import termios
                import tty
                self._tty_saved = termios.tcgetattr(fd)
                tty.setcbreak(fd)
                self._tty_fd = fd
            except (OSError, ImportError):
                return
        elif not stat.S_ISFIFO(os.fstat(fd).st_mode) and not stat.S_ISSOCK(os.fstat(fd).st_mode):
            return  # /dev/null or a file: nothing to wait for (epoll refuses them anyway)
        try:
            loop.add_reader(fd, self._on_stdin)
        except (OSError, ValueError) as err:
            log.debug("no commands from stdin: %s", err)
            self._restore_tty()
            return
        self._stdin_fd = fd

    def _on_stdin(self) -> None:
        assert self._stdin_fd is not None
        try:
            data = os.read(self._stdin_fd, 1024).decode(errors="replace")
        except OSError:
            data = ""
        if not data:  # EOF
            asyncio.get_running_loop().remove_reader(self._stdin_fd)
            self._stdin_fd = None
            return
        if self._tty_fd is not None:
            verbs = [parse(c) for c in data if not c.isspace()]
        else:
            self._stdin_buf += data
            *lines, self._stdin_buf = self._stdin_buf.split("\n")
            verbs = [parse(x) for x in lines if x.strip()]
        for verb in verbs:
            if verb is None:
                print(f"reconfleet fly: unknown key ({HELP})", file=sys.stderr)
                continue
            t = asyncio.get_running_loop().create_task(self._say(verb))
            self._tasks.add(t)
            t.add_done_callback(self._tasks.discard)

    async def _say(self, verb: str) -> None:
        print(f"reconfleet fly: {await self.run(verb)}", file=sys.stderr)

    def _restore_tty(self) -> None:
        if self._tty_fd is not None and self._tty_saved is not None:
            import termios
            with contextlib.suppress(OSError):
                termios.tcsetattr(self._tty_fd, termios.TCSADRAIN, self._tty_saved)
        self._tty_fd = None

    async def close(self) -> None:
        if self._stdin_fd is not None:
            with contextlib.suppress(Exception):
                asyncio.get_running_loop().remove_reader(self._stdin_fd)
            self._stdin_fd = None
        self._restore_tty()
        for t in list(self._tasks):
            t.cancel()
        if self._tasks:
            await asyncio.gather(*self._tasks, return_exceptions=True)
        if self._server is not None:
            self._server.close()
            with contextlib.suppress(Exception):  # 3.12+: waits for connected clients too
                await asyncio.wait_for(self._server.wait_closed(), 1.0)
            self._server = None
        if self.socket_path is not None:
            with contextlib.suppress(FileNotFoundError):
                self.socket_path.unlink()
