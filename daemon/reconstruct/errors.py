"""The reconstruction loop's errors (part of the daemon's exception tree, so the CLI prints
them as one line)."""

from __future__ import annotations

from daemon.errors import DaemonError


class ReconstructError(DaemonError):
    """Rendering, reconstruction or scoring cannot go on; ``stage`` names where (may be "")."""

    def __init__(self, reason: str, stage: str = "") -> None:
        super().__init__(f"{stage}: {reason}" if stage else reason)
        self.stage = stage
