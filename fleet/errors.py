"""The fleet's exception tree: every error carries the vehicle id (or None) and the reason."""

from __future__ import annotations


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


class CommandFailed(FleetError):
    """A vehicle refused or did not acknowledge a command."""


class CommandTimeout(CommandFailed):
    """A blocking MAVSDK call did not return within ``command_timeout_s`` (its thread is left
    to finish on its own; the pool is sized for that)."""


class SafetyStop(FleetError):
    """The flight was stopped for a safety reason (separation, fence, lost vehicle...)."""
