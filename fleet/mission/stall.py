"""What a fleet mission does when its ground process stalls.

A stall is seen by the dead-man (fleet.safety.deadman: its thread, or a missed beat of the
mission's loops) and answered here, once per stall: mission time stops at the stall's start
(the mission clock, the return legs' and the vehicles' own return clocks), no vehicle gets
another setpoint, the vehicles that were streaming count as held by the mission (so
``resume()`` re-enters offboard) and the fleet is PAUSED until an operator resumes. During the
return legs (a safe end) no operator is waited for: ``MissionCore.return_stalled`` makes
``fleet.mission.phases._fly_return`` continue them once the dead-man's Hold commands ran.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
from typing import Any, Protocol

from fleet.mission.state import FleetPhase
from fleet.mission.types import FlightEvent
from fleet.mission.vehicle_run import _VehicleRun
from fleet.safety.deadman import DeadMan
from fleet.stream.clock import Clock


class _StalledMission(Protocol):
    """What the answer touches of the mission (fleet.mission.core.MissionCore)."""

    deadman: DeadMan
    clock: Clock
    return_clock: Clock | None
    runs: dict[str, _VehicleRun]
    return_stalled: bool

    @property
    def phase(self) -> FleetPhase: ...

    def home_clocks(self) -> list[Clock]: ...

    def set_phase(self, phase: str) -> None: ...

    def emit(self, kind: str, message: str, vehicle_id: str | None = None,
             level: int = logging.INFO, **data: Any) -> FlightEvent: ...


class _StallResponse:
    """A mission's answer to a ground-process stall (see the module docstring)."""

    def __init__(self, m: _StalledMission) -> None:
        self._m = m
        self._handled = False  # this stall was answered (until the dead-man is reset)
        self._loop: asyncio.AbstractEventLoop | None = None

    def bind(self, loop: asyncio.AbstractEventLoop) -> None:
        """The mission's event loop, where the dead-man thread's trip is handed."""
        self._loop = loop

    def handle(self) -> None:
        """Answer the stall the dead-man saw (at most once until it is reset)."""
        if self._handled:
            return
        self._handled = True
        m = self._m
        start = m.deadman.trip_stall_start_s
        m.clock.freeze(start)
        if m.return_clock is not None:
            m.return_clock.freeze(start)
        for c in m.home_clocks():
            c.freeze(start)
        for r in m.runs.values():
            if r.stream is not None:
                r.held_by_us = True
            r.stop_stream()
        if m.phase is FleetPhase.EXECUTING:
            m.set_phase(FleetPhase.PAUSED)
        gap = m.clock.now_s() - start if start is not None else float("nan")
        if m.phase is FleetPhase.RETURNING:  # the safe end goes on (fly_return)
            m.return_stalled = True
            m.emit("deadman_stall", f"ground process stalled for {gap:.2f} s during the "
                   "return legs: every vehicle commanded to Hold; the return legs continue",
                   level=logging.WARNING, stall_s=gap)
            return
        m.emit("deadman_stall", f"ground process stalled for {gap:.2f} s: mission paused, "
               "every vehicle commanded to Hold; resume to continue", level=logging.WARNING,
               stall_s=gap)

    def tripped_threadsafe(self, stall_start_s: float, results: dict[str, str]) -> None:
        """The dead-man's ``on_trip`` (its thread): handed to the mission's loop."""
        loop = self._loop
        if loop is not None:
            with contextlib.suppress(RuntimeError):
                loop.call_soon_threadsafe(self.tripped, stall_start_s, results)

    def tripped(self, stall_start_s: float, results: dict[str, str]) -> None:
        """The dead-man tripped and commanded Hold (``results`` per vehicle): answered, then
        the dead-man is armed again for the next stall."""
        m = self._m
        self.handle()
        m.emit("deadman", "event loop stalled: the dead-man commanded Hold on every "
               "vehicle", level=logging.WARNING, results=results,
               commanded_after_s=(m.deadman.trip_commanded_s or 0.0) - stall_start_s)
        m.deadman.reset()
        self._handled = False
