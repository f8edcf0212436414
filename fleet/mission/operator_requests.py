"""A fleet mission's operator requests and the waits they end.

An operator request (``abort``, ``return``, ``land``: fleet.mission.commands) does not act on
the vehicles itself: it is left pending for the running phase (fleet.mission.phases, sequence,
recovery, sorties), which takes it at its next check (``check_request`` raises
``_Interrupted``; ``take_request`` consumes it) or is woken by it in a wait
(``wait_for_request``, ``wait_until``). One request is pending at a time; a newer one replaces
it. ``_OperatorRequests`` is that part of ``fleet.mission.core.MissionCore`` (a mixin; all of
it runs on the mission's event loop).
"""

from __future__ import annotations

import asyncio
import contextlib
from collections.abc import Callable, Mapping

from fleet.link.protocol import VehicleLink
from fleet.params import FlightTolerances
from fleet.stream.waits import wait_for_condition


class _Interrupted(Exception):
    """An operator request (``abort``, ``return``, ``land``) ends the current phase."""

    def __init__(self, request: str) -> None:
        super().__init__(request)
        self.request = request


class _OperatorRequests:
    """The pending operator request and the waits it wakes (see the module docstring); the
    mission sets ``tol`` and ``vehicles``."""

    tol: FlightTolerances
    vehicles: Mapping[str, VehicleLink]

    def __init__(self) -> None:
        self._request: str | None = None
        self._wake = asyncio.Event()
        self._request_wakers: list[asyncio.Event] = []  # wait_until's events

    def request(self, what: str) -> None:
        """Ask the running phase to end: ``abort``, ``return`` or ``land`` (see ``Interrupted``)."""
        self._request = what
        self._wake.set()
        for ev in self._request_wakers:
            ev.set()

    @property
    def pending_request(self) -> str | None:
        return self._request

    def take_request(self) -> str | None:
        """The pending request, now consumed (None: there is none)."""
        req, self._request = self._request, None
        return req

    def check_request(self) -> None:
        """Raise ``Interrupted`` with the pending request, if there is one (consumed)."""
        req = self.take_request()
        if req is not None:
            raise _Interrupted(req)

    async def wait_for_request(self, timeout_s: float) -> None:
        """Until a request comes or ``timeout_s`` passed (the request stays pending)."""
        if self._request is not None:
            return
        self._wake.clear()
        with contextlib.suppress(TimeoutError):
            await asyncio.wait_for(self._wake.wait(), timeout_s)

    async def wait_until(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Until ``cond()`` (True) or ``timeout_s`` passed (False). ``cond`` is checked again at
        every telemetry arrival from any vehicle (fleet.link.telemetry.WAKES), at every operator
        request and, for what a clock drives, at least every ``tol.wait_recheck_s``."""
        ev = asyncio.Event()
        links = list(self.vehicles.values())
        for v in links:
            v.add_waker(ev)
        self._request_wakers.append(ev)
        try:
            return await wait_for_condition(cond, ev, timeout_s, self.tol.wait_recheck_s)
        finally:
            self._request_wakers.remove(ev)
            for v in links:
                v.remove_waker(ev)
