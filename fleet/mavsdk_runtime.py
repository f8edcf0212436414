"""Process-wide MAVSDK housekeeping: instance lifetime, log routing, the blocking-call executor.

- Every ``Mavsdk`` instance is tracked from creation until its owner destroyed it; one left over
  is destroyed explicitly at interpreter exit (never by the garbage collector, whose ``__del__``
  can run in the middle of another thread's work and abort the process).
- MAVSDK's own log lines (stdout by default) go to the ``mavsdk`` Python logger.
- Blocking MAVSDK calls run in the loop's default executor, sized by ``ensure_thread_pool``.
"""

from __future__ import annotations

import asyncio
import atexit
import concurrent.futures
import contextlib
import logging
from typing import Any

from mavsdk.asyncio import Mavsdk

_mavsdk_log = logging.getLogger("mavsdk")
_log_routed = False


# Every Mavsdk instance is kept alive here until its vehicle closes it. mavsdk's __del__ destroys
# the native instance from the garbage collector, at an arbitrary point of another thread's work,
# which can abort the process; so an instance is never left to the collector: one whose owner
# forgot to close it is destroyed explicitly at interpreter exit instead.
_LIVE_MAVSDK: set[Any] = set()


def new_mavsdk(cfg: Any) -> Any:
    """A new ``Mavsdk`` instance, kept alive until ``forget_mavsdk`` (after its destroy)."""
    m = Mavsdk(cfg)
    _LIVE_MAVSDK.add(m)
    return m


def forget_mavsdk(m: Any) -> None:
    """The instance was destroyed by its owner: stop tracking it."""
    _LIVE_MAVSDK.discard(m)


@atexit.register
def _destroy_leftover_mavsdk() -> None:
    for m in list(_LIVE_MAVSDK):
        with contextlib.suppress(Exception):
            m.destroy()
    _LIVE_MAVSDK.clear()


def route_mavsdk_logs() -> None:
    """Send MAVSDK's own log lines (stdout by default) to the ``mavsdk`` Python logger."""
    global _log_routed
    if _log_routed:
        return
    from mavsdk.logging import LogLevel, log_subscribe

    levels = {LogLevel.DEBUG: logging.DEBUG, LogLevel.INFO: logging.DEBUG,
              LogLevel.WARN: logging.WARNING, LogLevel.ERROR: logging.ERROR}

    def cb(level: Any, message: str, file: str | None, line: int) -> bool:
        _mavsdk_log.log(levels.get(level, logging.INFO), "%s", message)
        return True

    log_subscribe(cb)
    _log_routed = True


def ensure_thread_pool(size: int) -> None:
    """Give the running loop a default executor of ``size`` threads (MAVSDK calls block)."""
    loop = asyncio.get_running_loop()
    current = getattr(loop, "_default_executor", None)
    if isinstance(current, concurrent.futures.ThreadPoolExecutor) and \
            current._max_workers >= size:
        return
    loop.set_default_executor(concurrent.futures.ThreadPoolExecutor(
        max_workers=size, thread_name_prefix="mavsdk"))
