"""The daemon's side of the recovery's single-autopilot guard (fleet.mission.recovery_guard):
the fleet's ``duplicate_autopilot`` event becomes a daemon event at WARNING level and the
status's ``recovery.duplicate_autopilot`` names the vehicle with the evidence; no other event
adds it. (The guard itself, over MAVSDK: tests/test_fly_recovery.py.)"""

from __future__ import annotations

from typing import Any

from daemon.service import (
    FleetFollower,
    MissionContext,
    StateMachine,
    duplicate_autopilot_status,
)
from fleet.mission import FlightEvent


class Out:
    """A MissionOutput that keeps what it was told."""

    def __init__(self) -> None:
        self.events: list[tuple[str, str | None, str]] = []
        self.statuses = 0

    def event(self, kind: str, message: str, *, vehicle_id: str | None = None,
              data: dict[str, Any] | None = None, level: str = "info",
              record: bool = True) -> None:
        self.events.append((kind, vehicle_id, level))

    def publish_status(self) -> None:
        self.statuses += 1

    def transition(self, tr: Any) -> None:
        pass


def test_duplicate_autopilot_event_is_a_warning_and_in_the_recovery_status() -> None:
    ctx = MissionContext(sm=StateMachine(), vehicle_ids=["uav1", "uav2"])
    ctx.recovery = {"mission_id": "m1", "active": True, "run": 2}
    out = Out()
    follow = FleetFollower(ctx, out, lambda: True)  # type: ignore[arg-type]
    msg = "two autopilots answer with system id 2: in 2.0 s ...: landing it"
    follow._flight_event(FlightEvent("connected", "reconnected 2 of 2", None, {}, 0.0))
    assert "duplicate_autopilot" not in ctx.recovery
    follow._flight_event(FlightEvent("duplicate_autopilot", msg, "uav2",
                                     {"landing": True}, 0.0))
    assert out.events[-1] == ("duplicate_autopilot", "uav2", "warning")
    assert ctx.recovery["duplicate_autopilot"] == {"uav2": msg}
    assert ctx.recovery["mission_id"] == "m1" and out.statuses == 1


def test_in_flight_duplicate_autopilot_is_a_warning_and_in_the_status() -> None:
    """In flight (no recovery): the event is a WARNING, publishes the status at once, and the
    status carries the snapshot's ``duplicate_autopilot`` (fleet.mission.flight_watch)."""
    ctx = MissionContext(sm=StateMachine(), vehicle_ids=["uav1", "uav2"])
    out = Out()
    follow = FleetFollower(ctx, out, lambda: True)  # type: ignore[arg-type]
    msg = "two autopilots answer with system id 2: in 10.0 s ...: landing it"
    follow._flight_event(FlightEvent("duplicate_autopilot", msg, "uav2",
                                     {"landing": True, "in_flight": True}, 0.0))
    assert out.events[-1] == ("duplicate_autopilot", "uav2", "warning")
    assert out.statuses == 1 and ctx.recovery is None
    assert duplicate_autopilot_status({"duplicate_autopilot": {"uav2": msg}}) == {
        "duplicate_autopilot": {"uav2": msg}}
    assert duplicate_autopilot_status({"phase": "executing"}) == {}
    assert duplicate_autopilot_status(None) == {}
