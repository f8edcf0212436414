"""Process-wide MAVSDK housekeeping: instance lifetime, log routing, the blocking-call executor.

- Every ``Mavsdk`` instance is tracked from creation until its owner destroyed it; one left over
  is destroyed explicitly at interpreter exit (never by the garbage collector, whose ``__del__``
  can run in the middle of another thread's work and abort the process).
- Plugin objects (Telemetry, Action, ...) are kept the same way (``keep_plugin`` /
  ``destroy_plugin``): their ``__del__`` destroys the native plugin, which waits for MAVSDK's IO
  thread; run by the garbage collector inside MAVSDK's log callback (which holds MAVSDK's log
  mutex, which the IO thread needs) it deadlocks the process. Seen in the test suite: a
  collected Telemetry's destroy under the log callback, the IO thread waiting for the log
  mutex, every Python thread then waiting for the logging handler's lock.
- MAVSDK's own log lines (stdout by default) go to the ``mavsdk`` Python logger, through a queue
  and a thread of their own: the callback, called with MAVSDK's log mutex held (the IO thread
  logs too), only enqueues; formatting and the terminal's handlers run outside that mutex.
- Blocking MAVSDK calls run through ``call_blocking``: each on its own daemon thread, awaited
  with a deadline. Not in the loop's executor: a native call that never returns would hold a pool
  thread, and pool threads are joined when the loop closes and again at interpreter exit, so one
  hung call would keep ``fly`` alive after the vehicles landed; a daemon thread is abandoned at
  exit instead. (``ensure_thread_pool`` still sizes the default executor for other users.)
"""

from __future__ import annotations

import asyncio
import atexit
import concurrent.futures
import contextlib
import logging
import queue
import threading
from collections.abc import Callable
from typing import Any, TypeVar

from mavsdk.asyncio import Mavsdk

T = TypeVar("T")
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


_LIVE_PLUGINS: set[Any] = set()


def keep_plugin(plugin: T) -> T:
    """Keep a MAVSDK plugin object alive until ``destroy_plugin`` (never collected alive)."""
    _LIVE_PLUGINS.add(plugin)
    return plugin


def destroy_plugin(plugin: Any) -> None:
    """Destroy a plugin object explicitly (blocking: waits for MAVSDK's IO thread), then stop
    tracking it. Idempotent."""
    try:
        plugin.destroy()
    finally:
        _LIVE_PLUGINS.discard(plugin)


@atexit.register
def _destroy_leftover_mavsdk() -> None:
    for p in list(_LIVE_PLUGINS):
        with contextlib.suppress(Exception):
            p.destroy()
    _LIVE_PLUGINS.clear()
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
    lines: queue.SimpleQueue[tuple[int, str]] = queue.SimpleQueue()

    def cb(level: Any, message: str, file: str | None, line: int) -> bool:
        lines.put_nowait((levels.get(level, logging.INFO), message))  # nothing else here
        return True

    def drain() -> None:
        while True:
            lvl, msg = lines.get()
            with contextlib.suppress(Exception):  # a broken handler must not end the routing
                _mavsdk_log.log(lvl, "%s", msg)

    threading.Thread(target=drain, name="mavsdk-log", daemon=True).start()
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


async def call_blocking(fn: Callable[[], T], timeout_s: float, name: str = "mavsdk-call") -> T:
    """``fn()`` on a daemon thread of its own, its result (or exception) awaited for at most
    ``timeout_s``: ``TimeoutError`` after that, the thread left to finish (or hang) alone.
    Cancelling the awaiting task does not stop ``fn``; it only stops waiting for it."""
    loop = asyncio.get_running_loop()
    fut: asyncio.Future[T] = loop.create_future()

    def settle(ok: bool, value: Any) -> None:
        if fut.done():  # timed out or cancelled meanwhile
            return
        if ok:
            fut.set_result(value)
        else:
            fut.set_exception(value)

    def run() -> None:
        try:
            result: Any = fn()
            ok = True
        except BaseException as err:  # handed to the awaiting task, not lost on this thread
            result, ok = err, False
        with contextlib.suppress(RuntimeError):  # the loop closed: nobody waits any more
            loop.call_soon_threadsafe(settle, ok, result)

    threading.Thread(target=run, name=name, daemon=True).start()
    return await asyncio.wait_for(fut, timeout_s)
