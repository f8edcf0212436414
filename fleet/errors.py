"""The fleet's exception tree: every error carries the vehicle id (or None) and the reason."""

from __future__ import annotations

from dataclasses import dataclass


class FleetError(Exception):
    def __init__(self, reason: str, vehicle_id: str | None = None) -> None:
        super().__init__(reason if vehicle_id is None else f"vehicle {vehicle_id}: {reason}")
        self.reason = reason
        self.vehicle_id = vehicle_id


class ConnectionFailed(FleetError):
    """A vehicle did not answer, or answered with the wrong system id."""


class PreflightFailed(FleetError):
    """One or more preflight checks failed; ``failures`` maps vehicle id to its reasons."""

    def __init__(self, failures: dict[str, list[str]]) -> None:
        lines = [f"{vid}: {'; '.join(r)}" for vid, r in sorted(failures.items())]
        super().__init__("preflight failed: " + " | ".join(lines))
        self.failures = failures


@dataclass(frozen=True)
class StreamSteps:
    """One watched stream's reports (``reports``) over the guard's window: ``clock_back`` of
    the steps between consecutive ones went back in the autopilot's boot time, ``jumps``
    moved farther than a vehicle can (the largest impossible step ``max_jump_m``)."""

    stream: str
    reports: int
    clock_back: int
    jumps: int
    max_jump_m: float

    def describe(self) -> str:
        jumped = (f", {self.jumps} jumped faster than a vehicle moves" if self.jumps else "")
        far = f" (impossible steps up to {self.max_jump_m:.1f} m)" if self.max_jump_m else ""
        return (f"{self.stream}: {self.clock_back} of {self.reports} reports went back in boot "
                f"time{jumped}{far}")


@dataclass(frozen=True)
class AutopilotEvidence:
    """What one vehicle's link heard that one autopilot cannot send (fleet.safety.single_autopilot):
    over ``window_s`` s, the watched streams (``streams``) and ``heartbeats`` HEARTBEATs of
    ``system_id`` against at most ``heartbeats_max`` from one autopilot."""

    system_id: int
    window_s: float
    streams: tuple[StreamSteps, ...]
    heartbeats: int
    heartbeats_max: float

    @property
    def impossible_steps(self) -> int:
        return sum(s.clock_back + s.jumps for s in self.streams)

    def describe(self) -> str:
        seen = "; ".join(s.describe() for s in self.streams if s.clock_back or s.jumps)
        return (f"two autopilots answer with system id {self.system_id}: in {self.window_s:.1f} s "
                f"{seen or 'no impossible report'}; {self.heartbeats} heartbeats (one "
                f"autopilot: at most {self.heartbeats_max:.0f})")


class DuplicateAutopilot(PreflightFailed):
    """More than one autopilot answers on a vehicle's link with its system id (a duplicated
    MAV_SYS_ID, or another ground's autopilots on this port): commands would reach an aircraft
    we do not watch, so nothing is armed. ``evidence`` maps each such vehicle id to what its
    link heard; ``vehicle_id`` is the first of them (sorted); ``failures`` holds every
    preflight reason, these included."""

    def __init__(self, evidence: dict[str, AutopilotEvidence],
                 failures: dict[str, list[str]]) -> None:
        merged = {vid: list(r) for vid, r in failures.items()}
        for vid, ev in evidence.items():
            merged.setdefault(vid, []).insert(0, ev.describe())
        super().__init__(merged)
        self.evidence = evidence
        self.vehicle_ids = sorted(evidence)
        self.vehicle_id = self.vehicle_ids[0] if self.vehicle_ids else None


class CommandFailed(FleetError):
    """A vehicle refused or did not acknowledge a command."""


class CommandTimeout(CommandFailed):
    """A blocking MAVSDK call did not return within ``command_timeout_s`` (its thread is left
    to finish on its own; the pool is sized for that)."""


class SafetyStop(FleetError):
    """The flight was stopped for a safety reason (separation, fence, lost vehicle...)."""
