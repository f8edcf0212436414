"""A fleet mission's operator requests and the waits they end.

An operator request (``abort``, ``return``, ``land``: fleet.mission.commands) does not act on
the vehicles itself: it is left pending for the running phase (fleet.mission.phases, sequence,
recovery, sorties), which takes it at its next check (``check`` raises ``_Interrupted``;
``take`` consumes it) or is woken by it in a wait (``wait``, and ``MissionCore.wait_until``,
whose event is registered with ``add_waker``). One request is pending at a time; a newer one
replaces it. A mission holds one ``OperatorRequests`` (``MissionCore.requests``); all of it runs
on the mission's event loop.
"""

from __future__ import annotations

import asyncio
import contextlib


class _Interrupted(Exception):
    """An operator request (``abort``, ``return``, ``land``) ends the current phase."""

    def __init__(self, request: str) -> None:
        super().__init__(request)
        self.request = request


class OperatorRequests:
    """The pending operator request of a mission (see the module docstring). Owns the request
    (``pending``), the event a ``wait`` waits on and the events registered with
    ``add_waker``."""

    def __init__(self) -> None:
        self._pending: str | None = None
        self._posted = asyncio.Event()  # set by post; cleared by wait before it waits
        self._wakers: list[asyncio.Event] = []  # set by post (MissionCore.wait_until's)

    def post(self, what: str) -> None:
        """Ask the running phase to end: ``abort``, ``return`` or ``land`` (``_Interrupted``);
        replaces a request still pending."""
        self._pending = what
        self._posted.set()
        for ev in self._wakers:
            ev.set()

    @property
    def pending(self) -> str | None:
        """The request pending (not consumed), or None."""
        return self._pending

    def take(self) -> str | None:
        """The pending request, now consumed (None: there is none)."""
        req, self._pending = self._pending, None
        return req

    def check(self) -> None:
        """Raise ``_Interrupted`` with the pending request, if there is one (consumed)."""
        req = self.take()
        if req is not None:
            raise _Interrupted(req)

    async def wait(self, timeout_s: float) -> None:
        """Until a request comes or ``timeout_s`` passed (the request stays pending)."""
        if self._pending is not None:
            return
        self._posted.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._posted.wait(), timeout_s)

    def add_waker(self, event: asyncio.Event) -> None:
        """Set ``event`` at every request until ``remove_waker``."""
        self._wakers.append(event)

    def remove_waker(self, event: asyncio.Event) -> None:
        with contextlib.suppress(ValueError):
            self._wakers.remove(event)
