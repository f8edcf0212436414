"""``reconfleet daemon -c CONFIG.yaml``: run the mission service until SIGINT/SIGTERM.

With systemd (``deploy/reconfleet.service``, ``Type=notify``) the daemon sends ``READY=1`` to
``$NOTIFY_SOCKET`` once its zenoh session and queryables are up, ``STOPPING=1`` when it starts its
safe shutdown, and ``WATCHDOG=1`` with every status tick when ``$WATCHDOG_USEC`` is set. The
notification is a unix datagram written directly (no extra dependency).
"""

from __future__ import annotations

import argparse
import asyncio
import logging
import os
import socket

from daemon.config import load_config

log = logging.getLogger(__name__)


class SystemdNotifier:
    """sd_notify(3) over ``$NOTIFY_SOCKET``; silent no-op when not run by systemd."""

    def __init__(self) -> None:
        addr = os.environ.get("NOTIFY_SOCKET", "")
        if addr.startswith("@"):  # abstract namespace
            addr = "\0" + addr[1:]
        self._addr = addr
        self._watchdog = bool(os.environ.get("WATCHDOG_USEC"))
        self._sock: socket.socket | None = None
        if addr:
            try:
                self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            except OSError as err:
                log.warning("cannot open the systemd notify socket: %s", err)

    def __call__(self, message: str) -> None:
        if self._sock is None or (message.startswith("WATCHDOG") and not self._watchdog):
            return
        try:
            self._sock.sendto(message.encode(), self._addr)
        except OSError as err:
            log.debug("sd_notify %s failed: %s", message, err)

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def run_daemon(args: argparse.Namespace) -> int:
    from daemon.service.service import Daemon

    cfg = load_config(args.config)
    if args.missions_dir:
        cfg = cfg.model_copy(update={"missions_dir": args.missions_dir})
    notifier = SystemdNotifier()
    try:
        return asyncio.run(Daemon(cfg, notify=notifier).run())
    finally:
        notifier.close()


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("daemon", help="run the mission service (zenoh ground-station interface)",
                       description=__doc__.split("\n\n")[0] if __doc__ else None)
    p.add_argument("-c", "--config", help="reconfleet config YAML (default: built-in demo)")
    p.add_argument("--missions-dir", help="override missions_dir of the config")
    p.set_defaults(func=run_daemon)
