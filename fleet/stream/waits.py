"""Waiting for a condition on an event, with a deadline on the event loop's clock (the
mission's ``TimeSource``: asyncio's with ``MonotonicTime``, virtual with ``VirtualTimeLoop``).

``wait_for_condition`` is the one way the fleet waits for something that other code makes
true: whoever changes what the condition reads sets the event (a telemetry callback, an
operator request, a phase change); nothing sleeps in a loop to look again.
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable


async def wait_for_condition(cond: Callable[[], bool], changed: asyncio.Event, timeout_s: float,
                             recheck_s: float | None = None) -> bool:
    """Until ``cond()`` (True) or ``timeout_s`` passed (False).

    ``cond`` is checked now and again every time ``changed`` is set (it is cleared before each
    wait, so a set between two checks is not lost: nothing runs between the check and the
    clear). With ``recheck_s`` it is also checked at least that often, for conditions that
    depend on a clock as well as on what sets ``changed``.
    """
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while not cond():
        left = deadline - loop.time()
        if left <= 0:
            return False
        changed.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(changed.wait(),
                                   left if recheck_s is None else min(left, recheck_s))
    return True
