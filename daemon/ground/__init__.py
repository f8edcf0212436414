"""Ground-station tools: the client, the live watch view, which session speaks for the fleet.

Modules: client, daemon_source, status_tracker, watch, watch_model.
"""

# The public face of daemon.ground: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.ground.client import (
        DEFAULT_TTL_S,
        NO_REPLY,
        CommandReply,
        DaemonClient,
        DaemonUnreachable,
    )
    from daemon.ground.daemon_source import DaemonSource, Deliver, StatusQuery, status_of_reply
    from daemon.ground.status_tracker import StateOrder, StatusTracker
    from daemon.ground.watch import (
        LEVEL_STYLE,
        PlainPrinter,
        attach,
        render,
        run_watch,
        summary_line,
    )
    from daemon.ground.watch_model import (
        ACTIVE_STATES,
        TERMINAL_STATES,
        SeparationLimits,
        WatchModel,
    )

__all__ = [
    "ACTIVE_STATES",
    "DEFAULT_TTL_S",
    "LEVEL_STYLE",
    "NO_REPLY",
    "TERMINAL_STATES",
    "CommandReply",
    "DaemonClient",
    "DaemonSource",
    "DaemonUnreachable",
    "Deliver",
    "PlainPrinter",
    "SeparationLimits",
    "StateOrder",
    "StatusQuery",
    "StatusTracker",
    "WatchModel",
    "attach",
    "render",
    "run_watch",
    "status_of_reply",
    "summary_line",
]

_LAZY = {
    "ACTIVE_STATES": "daemon.ground.watch_model",
    "DEFAULT_TTL_S": "daemon.ground.client",
    "LEVEL_STYLE": "daemon.ground.watch",
    "NO_REPLY": "daemon.ground.client",
    "TERMINAL_STATES": "daemon.ground.watch_model",
    "CommandReply": "daemon.ground.client",
    "DaemonClient": "daemon.ground.client",
    "DaemonSource": "daemon.ground.daemon_source",
    "DaemonUnreachable": "daemon.ground.client",
    "Deliver": "daemon.ground.daemon_source",
    "PlainPrinter": "daemon.ground.watch",
    "SeparationLimits": "daemon.ground.watch_model",
    "StateOrder": "daemon.ground.status_tracker",
    "StatusQuery": "daemon.ground.daemon_source",
    "StatusTracker": "daemon.ground.status_tracker",
    "WatchModel": "daemon.ground.watch_model",
    "attach": "daemon.ground.watch",
    "render": "daemon.ground.watch",
    "run_watch": "daemon.ground.watch",
    "status_of_reply": "daemon.ground.daemon_source",
    "summary_line": "daemon.ground.watch",
}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
