"""The daemon's queue of events to send (daemon.service.zenoh_iface.DaemonZenoh.pump_events):
bounded, and safety never dropped.

``EventQueue(max_len)`` holds the serialised events in order. At ``max_len``
(``zenoh.event_queue_max``) a new event first drops the OLDEST droppable event waiting; when
none waits, a droppable newcomer is itself dropped. Droppable: an ``info`` event whose kind is
not in ``KEPT_KINDS`` (status texts, flight-mode changes, captures, ...: what the status and
telemetry say again anyway). Never dropped: state changes and the other ``KEPT_KINDS``, and
every ``warning`` or ``error`` event (separation, failsafe, fence, link loss, land timeouts,
internal errors): with only those waiting, the queue grows past ``max_len`` rather than lose
one. Drops are counted (``dropped``) and logged: WARNING the first time, DEBUG after.
Used on the event loop only.
"""

from __future__ import annotations

import asyncio
import logging
from collections import deque

log = logging.getLogger(__name__)
#: info events that are never dropped (the mission's course: what a client reconstructs it from)
KEPT_KINDS = frozenset({"state", "phase", "summary", "shutdown", "recovery", "not_down",
                        "internal_error", "landed", "command", "plan_check", "flight"})


def droppable(kind: str, level: str) -> bool:
    """May an event of ``kind`` at ``level`` be dropped from a full queue?"""
    return level in ("debug", "info") and kind not in KEPT_KINDS


class EventQueue:
    """See the module docstring."""

    def __init__(self, max_len: int) -> None:
        self.max_len = max_len
        self.dropped = 0
        self._items: deque[tuple[bool, str, bytes]] = deque()
        self._ready = asyncio.Event()

    def __len__(self) -> int:
        return len(self._items)

    def empty(self) -> bool:
        return not self._items

    def put(self, data: bytes, kind: str, level: str) -> None:
        """Queue ``data`` (an event of ``kind`` at ``level``), dropping as the docstring says."""
        can_drop = droppable(kind, level)
        if len(self._items) >= self.max_len:
            victim = next((i for i, (d, _, _) in enumerate(self._items) if d), None)
            if victim is not None:
                _, gone, _ = self._items[victim]
                del self._items[victim]
                self._drop(gone)
            elif can_drop:
                self._drop(kind)
                return
        self._items.append((can_drop, kind, data))
        self._ready.set()

    def _drop(self, kind: str) -> None:
        self.dropped += 1
        logf = log.warning if self.dropped == 1 else log.debug
        logf("event queue full (%d): a %s event dropped (%d dropped so far; safety and state "
             "events are never dropped)", self.max_len, kind, self.dropped)

    def get_nowait(self) -> bytes:
        """The oldest event; ``IndexError`` when empty."""
        data = self._items.popleft()[2]
        if not self._items:
            self._ready.clear()
        return data

    async def get(self) -> bytes:
        """The oldest event, once there is one."""
        while not self._items:
            self._ready.clear()
            await self._ready.wait()
        return self.get_nowait()

    def kinds(self) -> list[str]:
        """The kinds waiting, oldest first."""
        return [k for _, k, _ in self._items]


__all__ = ["KEPT_KINDS", "EventQueue", "droppable"]
