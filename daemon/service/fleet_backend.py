"""How the daemon's missions reach their vehicles and read the time: ``FleetBackend``.

The daemon makes one ``fleet.mission.FleetMission`` per started mission
(daemon.service.mission_ops) and one ``fleet.mission.RecoveryMission`` per recovered one
(daemon.service.recovery); both take the vehicles' ``VehicleLink`` factory and the mission's
``TimeSource`` from here. The default is the real thing: MAVSDK links
(``fleet.link.mavsdk_link``, imported when the first mission is made) and the monotonic clock
that asyncio's loop reads. A daemon driven in virtual time (tests/vt_daemon_helpers.py) is
given the links of an in-process simulated fleet (``fleet.sim.links_for``) and the
``VirtualTime`` of its ``VirtualTimeLoop``: the same daemon code then flies minutes of mission
in seconds. ``time_source`` is also the clock of the daemon's own periodic work
(daemon.service.publishing.Publisher: status, telemetry, state.json; daemon.service.shutdown),
so it must be the clock of the loop the daemon runs on.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

from daemon.config import ReconfleetConfig
from fleet.stream import MonotonicTime, TimeSource

if TYPE_CHECKING:
    from fleet.link import LinkFactory
    from fleet.mission import FleetMission, MissionRecorder, RecoveryMission
    from planner.io import Plan


@dataclass(frozen=True)
class FleetBackend:
    """The vehicles' link factory (None: MAVSDK, imported only when a mission is made) and
    the one clock of the daemon's missions (module docstring)."""

    links: LinkFactory | None = None
    time_source: TimeSource = field(default_factory=MonotonicTime)

    def mission(self, plan: Plan, cfg: ReconfleetConfig,
                recorder: MissionRecorder) -> FleetMission:
        """The FleetMission of a started mission (``MissionFactory``)."""
        from fleet.mission import FleetMission

        return FleetMission(plan, cfg.fleet, cfg.flight, cfg.planner.safety, recorder,
                            time_source=self.time_source, links=self._links())

    def recovery(self, plan: Plan, cfg: ReconfleetConfig,
                 recorder: MissionRecorder) -> RecoveryMission:
        """The RecoveryMission of an interrupted one (``RecoveryFactory``)."""
        from fleet.mission import RecoveryMission

        return RecoveryMission(plan, cfg.fleet, cfg.flight, cfg.planner.safety, recorder,
                               time_source=self.time_source, links=self._links())

    def _links(self) -> LinkFactory:
        if self.links is not None:
            return self.links
        from fleet.link import mavsdk_link

        return mavsdk_link


__all__ = ["FleetBackend"]
