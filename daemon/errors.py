"""The daemon's exception tree."""

from __future__ import annotations


class DaemonError(Exception):
    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason


class ConfigError(DaemonError):
    """A config file is missing or invalid; ``path`` and ``field`` name the problem."""

    def __init__(self, path: str, reason: str, field: str | None = None) -> None:
        where = f"{path}" + (f": {field}" if field else "")
        super().__init__(f"{where}: {reason}")
        self.path = path
        self.field = field


class CommandRejected(DaemonError):
    """A ground-station command was refused; ``verb`` and ``state`` say which and when."""

    def __init__(self, verb: str, reason: str, state: str) -> None:
        super().__init__(f"{verb}: {reason} (state {state})")
        self.verb = verb
        self.state = state
