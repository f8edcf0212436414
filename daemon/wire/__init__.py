"""The wire contract shared by the daemon and every ground-station client: the typed payload
models, the payload builders and the commands.

Modules: commands, models, payloads.
"""

# The public face of daemon.wire: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from daemon.wire.commands import (
        COMMAND_MODELS,
        MAX_JSON_CONTAINERS,
        MAX_JSON_DEPTH,
        MAX_PAYLOAD_BYTES,
        Command,
        DropCommand,
        PlanCommand,
        ReasonCommand,
        ResumeCommand,
        StartCommand,
        json_depth_over,
        merged_planner_params,
        parse_command,
        reply_body,
    )
    from daemon.wire.models import (
        EVENT_SCHEMA,
        PROGRESS_SCHEMA,
        REPLY_SCHEMA,
        SCHEMA_MODELS,
        STATUS_SCHEMA,
        TELEMETRY_SCHEMA,
        CaptureProgress,
        EventPayload,
        Level,
        PayloadError,
        ProgressPayload,
        ReplyPayload,
        StatusPayload,
        TelemetryPayload,
        Vec3,
        VehicleCaptures,
        VehicleStatus,
        WirePayload,
        describe_validation_error,
        parse,
        parse_event,
        parse_progress,
        parse_reply,
        parse_status,
        parse_telemetry,
        status_overtaken,
    )
    from daemon.wire.payloads import (
        build_event,
        build_progress,
        build_status,
        build_telemetry,
        event_payload,
        link_quality,
        progress_payload,
        separation_now_m,
        status_payload,
        telemetry_payload,
        vehicle_summary,
        vehicles_of,
    )
    from daemon.wire.zenoh_keys import KeySpace, dumps, session_config

__all__ = [
    "COMMAND_MODELS",
    "EVENT_SCHEMA",
    "MAX_JSON_CONTAINERS",
    "MAX_JSON_DEPTH",
    "MAX_PAYLOAD_BYTES",
    "PROGRESS_SCHEMA",
    "REPLY_SCHEMA",
    "SCHEMA_MODELS",
    "STATUS_SCHEMA",
    "TELEMETRY_SCHEMA",
    "CaptureProgress",
    "Command",
    "DropCommand",
    "EventPayload",
    "KeySpace",
    "Level",
    "PayloadError",
    "PlanCommand",
    "ProgressPayload",
    "ReasonCommand",
    "ReplyPayload",
    "ResumeCommand",
    "StartCommand",
    "StatusPayload",
    "TelemetryPayload",
    "Vec3",
    "VehicleCaptures",
    "VehicleStatus",
    "WirePayload",
    "build_event",
    "build_progress",
    "build_status",
    "build_telemetry",
    "describe_validation_error",
    "dumps",
    "event_payload",
    "json_depth_over",
    "link_quality",
    "merged_planner_params",
    "parse",
    "parse_command",
    "parse_event",
    "parse_progress",
    "parse_reply",
    "parse_status",
    "parse_telemetry",
    "progress_payload",
    "reply_body",
    "separation_now_m",
    "session_config",
    "status_overtaken",
    "status_payload",
    "telemetry_payload",
    "vehicle_summary",
    "vehicles_of",
]

_LAZY = {
    "COMMAND_MODELS": "daemon.wire.commands",
    "EVENT_SCHEMA": "daemon.wire.models",
    "MAX_JSON_CONTAINERS": "daemon.wire.commands",
    "MAX_JSON_DEPTH": "daemon.wire.commands",
    "MAX_PAYLOAD_BYTES": "daemon.wire.commands",
    "PROGRESS_SCHEMA": "daemon.wire.models",
    "REPLY_SCHEMA": "daemon.wire.models",
    "SCHEMA_MODELS": "daemon.wire.models",
    "STATUS_SCHEMA": "daemon.wire.models",
    "TELEMETRY_SCHEMA": "daemon.wire.models",
    "CaptureProgress": "daemon.wire.models",
    "Command": "daemon.wire.commands",
    "DropCommand": "daemon.wire.commands",
    "EventPayload": "daemon.wire.models",
    "KeySpace": "daemon.wire.zenoh_keys",
    "Level": "daemon.wire.models",
    "PayloadError": "daemon.wire.models",
    "PlanCommand": "daemon.wire.commands",
    "ProgressPayload": "daemon.wire.models",
    "ReasonCommand": "daemon.wire.commands",
    "ReplyPayload": "daemon.wire.models",
    "ResumeCommand": "daemon.wire.commands",
    "StartCommand": "daemon.wire.commands",
    "StatusPayload": "daemon.wire.models",
    "TelemetryPayload": "daemon.wire.models",
    "Vec3": "daemon.wire.models",
    "VehicleCaptures": "daemon.wire.models",
    "VehicleStatus": "daemon.wire.models",
    "WirePayload": "daemon.wire.models",
    "build_event": "daemon.wire.payloads",
    "build_progress": "daemon.wire.payloads",
    "build_status": "daemon.wire.payloads",
    "build_telemetry": "daemon.wire.payloads",
    "describe_validation_error": "daemon.wire.models",
    "dumps": "daemon.wire.zenoh_keys",
    "event_payload": "daemon.wire.payloads",
    "json_depth_over": "daemon.wire.commands",
    "link_quality": "daemon.wire.payloads",
    "merged_planner_params": "daemon.wire.commands",
    "parse": "daemon.wire.models",
    "parse_command": "daemon.wire.commands",
    "parse_event": "daemon.wire.models",
    "parse_progress": "daemon.wire.models",
    "parse_reply": "daemon.wire.models",
    "parse_status": "daemon.wire.models",
    "parse_telemetry": "daemon.wire.models",
    "progress_payload": "daemon.wire.payloads",
    "reply_body": "daemon.wire.commands",
    "separation_now_m": "daemon.wire.payloads",
    "session_config": "daemon.wire.zenoh_keys",
    "status_overtaken": "daemon.wire.models",
    "status_payload": "daemon.wire.payloads",
    "telemetry_payload": "daemon.wire.payloads",
    "vehicle_summary": "daemon.wire.payloads",
    "vehicles_of": "daemon.wire.payloads",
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
