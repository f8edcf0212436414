"""Following the fleet: ``FleetFollower`` moves the daemon's state machine after the fleet's
phase changes (``follow_phase``, edge-triggered) and hands the flight events of a
``fleet.mission.FleetMission`` (its ``on_event`` callback, on the loop or on a thread) to the
daemon's ``MissionOutput``: published as events, a pause or hold noted in the
``MissionContext`` (its ``pause_id``). Used by daemon.service.mission_ops.MissionController.
"""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import TYPE_CHECKING

from daemon.service.mission_context import MissionContext, MissionOutput
from daemon.service.state import PHASE_EVENTS

if TYPE_CHECKING:
    from fleet import MissionHandle
    from fleet.mission import FlightEvent

__all__ = ["WARNING_KINDS", "FleetFollower"]

WARNING_KINDS = ("warning", "separation", "failsafe", "fence", "duplicate_autopilot")


class FleetFollower:
    """The fleet's phase and flight events, followed for one mission at a time (``attach``)."""

    def __init__(self, ctx: MissionContext, out: MissionOutput,
                 flight_running: Callable[[], bool]) -> None:
        self.ctx = ctx
        self.out = out
        self._flight_running = flight_running
        self._loop: asyncio.AbstractEventLoop | None = None
        self._last_phase: str | None = None

    def attach(self, mission: MissionHandle) -> None:
        """Follow ``mission`` (on the running loop): its events come to ``_on_flight_event``."""
        self._loop = asyncio.get_running_loop()
        self._last_phase = None
        mission.on_event.append(self._on_flight_event)

    def follow_phase(self, phase: str | None) -> None:
        """Follow the fleet's phase CHANGES (edge-triggered: after an operator's resume the
        fleet still says "paused" until its clock ramp ends; that is not a new pause). The
        phase followed is the fleet's now: ``phase`` may have been read before an await (the
        telemetry loop's snapshot) and be older than a pause that came meanwhile."""
        m = self.ctx.mission
        if m is not None:
            phase = str(m.phase)
        if not phase or phase == self._last_phase:
            return
        self._last_phase = str(phase)
        ev = PHASE_EVENTS.get(str(phase))
        if ev is None or (ev in ("landed", "aborted", "failed") and self._flight_running()):
            return  # terminal phases are taken from run()'s result, not from a snapshot
        self.out.transition(self.ctx.sm.event(ev, f"fleet phase {phase}"))

    def _on_flight_event(self, ev: FlightEvent) -> None:
        """FleetMission's event callback (on the loop, or a thread: handed to the loop)."""
        loop = self._loop
        if loop is None:
            return
        try:
            on_loop = asyncio.get_running_loop() is loop
        except RuntimeError:
            on_loop = False
        if on_loop:
            self._flight_event(ev)
        elif not loop.is_closed():
            loop.call_soon_threadsafe(self._flight_event, ev)

    def _flight_event(self, ev: FlightEvent) -> None:
        kind, data = ev.kind, dict(ev.data or {})
        self.out.event(kind, ev.message, vehicle_id=ev.vehicle_id, data=data,
                       level="warning" if kind in WARNING_KINDS else "info",
                       record=False)  # FleetMission records its own events
        if kind == "phase":
            self.follow_phase(data.get("phase") or data.get("to"))
        if kind == "duplicate_autopilot" and self.ctx.recovery is None:
            self.out.publish_status()  # the status's duplicate_autopilot (the snapshot's)
        if kind == "duplicate_autopilot" and self.ctx.recovery is not None:
            # a recovered vehicle whose link hears two autopilots (fleet.mission.recovery_guard)
            twins = {**(self.ctx.recovery.get("duplicate_autopilot") or {}),
                     str(ev.vehicle_id): ev.message}
            self.ctx.recovery = {**self.ctx.recovery, "duplicate_autopilot": twins}
            self.out.publish_status()
        if kind == "resume_failed":
            self.out.transition(self.ctx.sm.event("paused", ev.message or "resume failed"))
        if kind in ("paused", "resume_failed", "swap") or data.get("action") in ("pause",
                                                                                 "hold"):
            self.ctx.new_pause(str(data.get("reason") or kind))
            self.out.publish_status()
