"""What the daemon's parts share: the mission state (declared once, here) and the typed
interfaces between them.

``daemon.service.service.Daemon`` wires three parts, each injected into the next:

- the zenoh interface (``daemon.service.zenoh_iface.DaemonZenoh``): session, keys, queryables;
- the publisher (``daemon.service.publishing.Publisher``, implements ``MissionOutput``): status,
  progress, events, telemetry, state.json;
- the controllers (``daemon.service.planning_ops.PlanningController`` and
  ``daemon.service.mission_ops.MissionController``): planning, flight, recovery. They write the
  ``MissionContext``; the publisher reads it.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Coroutine
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

from daemon.config import ReconfleetConfig
from daemon.service.persistence import MissionLog
from daemon.service.state import StateMachine, Transition
from daemon.wire.models import Level

if TYPE_CHECKING:
    from fleet import MissionHandle
    from fleet.mission import FleetMission, MissionRecorder
    from planner.io import Plan

log = logging.getLogger(__name__)

#: start a task in the daemon's TaskGroup: (coroutine, name) -> task (a failure stops the
#: daemon safely, see daemon.service.service.Daemon.spawn)
Spawn = Callable[[Coroutine[Any, Any, None], str], "asyncio.Task[None]"]
#: the FleetMission of a started (or SWAP-recovered) mission: (plan, config, recorder) -> mission
#: (daemon.service.mission_ops.default_mission_factory: over MAVSDK)
MissionFactory = Callable[["Plan", ReconfleetConfig, "MissionRecorder"], "FleetMission"]


@dataclass
class MissionContext:
    """The daemon's mission state. ``mission`` is the flying (or recovered) FleetMission,
    ``plan``/``plan_meta`` the loaded plan and what the status says of it
    (daemon.service.mission_ops.
    plan_info), ``planning`` the planning progress, ``unfinished`` the missions found
    unfinished at start-up, ``pause_id``/``pause_reason`` the pause a resume must name,
    ``recovery`` the recovery block of the status (daemon.service.recovery)."""

    sm: StateMachine
    vehicle_ids: list[str]
    mission: MissionHandle | None = None
    mission_log: MissionLog | None = None
    plan: Plan | None = None
    plan_meta: dict[str, Any] | None = None
    planning: dict[str, Any] | None = None
    unfinished: list[dict[str, Any]] = field(default_factory=list)
    last_error: str | None = None
    pause_id: int = 0
    pause_reason: str | None = None
    recovery: dict[str, Any] | None = None

    def snapshot(self) -> dict[str, Any] | None:
        """The mission's snapshot (fleet.mission.fleet_mission.FleetMission.snapshot), None without
        one."""
        m = self.mission
        if m is None:
            return None
        try:
            snap = m.snapshot()
        except Exception:
            log.debug("snapshot failed", exc_info=True)
            return None
        return snap if isinstance(snap, dict) else None

    def new_pause(self, reason: str) -> None:
        self.pause_id += 1
        self.pause_reason = reason
        log.info("pause %d: %s", self.pause_id, reason)


class MissionOutput(Protocol):
    """What the controllers tell the outside world (daemon.service.publishing.Publisher)."""

    def event(self, kind: str, message: str, *, vehicle_id: str | None = None,
              data: dict[str, Any] | None = None, level: Level = "info",
              record: bool = True) -> None:
        """Publish an event (reliable) and record it in the mission log (``record``)."""

    def transition(self, tr: Transition) -> None:
        """A state machine transition happened: event, state.json and status."""

    def publish_status(self) -> None: ...

    async def write_final_state(self, state: str) -> None:
        """state.json with the mission's terminal state, before its summary."""

    def publish_progress(self) -> None: ...

    def serve_plan(self, plan_bytes: bytes | None) -> None:
        """What the ``plan`` queryable answers (None: no plan)."""

    async def release_vehicles(self) -> None:
        """Withdraw the vehicles' liveliness tokens (their connections are closed)."""
