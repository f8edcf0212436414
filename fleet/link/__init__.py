"""One vehicle over MAVSDK: connection, telemetry, commands, PX4's rules.

Modules: protocol (``VehicleLink``, ``CameraLink``: what a mission needs from one vehicle),
vehicle (the MAVSDK implementation; ``mavsdk_link`` its factory), discovery (its wait for the
autopilot), setpoint_send (its offboard setpoint send, ``Vehicle.setpoints``), camera (its camera
and gimbal), telemetry (the ground side's telemetry store, ``Vehicle.telemetry``, shared with the
in-process link of fleet.sim.inprocess), report_watch (the raw reports the single-autopilot
guard reads, ``VehicleTelemetry.report_watch``), config, mavsdk_runtime, px4_rules.
"""

# The public face of fleet.link: written by deploy/faces.py (bash deploy/dev.sh faces);
# re-run it instead of editing what follows the docstring.
from __future__ import annotations

from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from fleet.link.camera import GIMBAL_EXTRA_S, CameraControl
    from fleet.link.config import (
        DEFAULT_BASE_PORT,
        LISTEN_SCHEMES,
        WILDCARD_HOST,
        FleetConfig,
        VehicleConfig,
        default_fleet,
        endpoint_key,
        same_endpoint,
    )
    from fleet.link.discovery import discover_autopilot
    from fleet.link.mavsdk_runtime import (
        call_blocking,
        destroy_plugin,
        ensure_thread_pool,
        forget_mavsdk,
        keep_plugin,
        new_mavsdk,
        route_mavsdk_logs,
    )
    from fleet.link.offboard_direct import DirectOffboard, PackedSetpoint, pack
    from fleet.link.pose_history import KEEP_SAMPLES, PoseHistory
    from fleet.link.protocol import CameraLink, LinkFactory, VehicleLink
    from fleet.link.px4_rules import (
        HOLDING_MODES,
        MANUAL_MODES,
        TAKEOFF_ALT_TEXT,
        announced_takeoff_alt_m,
        leave_offboard_on_ground,
    )
    from fleet.link.report_watch import POSITION_STREAM, REPORTS_KEEP, STAMPED, Report, ReportWatch
    from fleet.link.setpoint_send import SetpointSender
    from fleet.link.telemetry import (
        DISCRETE,
        MAV_STATE_CRITICAL,
        PX4_MAIN_MODE_OFFBOARD,
        STATUS_TEXT_KEEP,
        STREAMS,
        WAKES,
        Listener,
        ReadThrough,
        TelemetrySnapshot,
        VehicleTelemetry,
    )
    from fleet.link.vehicle import Vehicle, mavsdk_link

__all__ = [
    "DEFAULT_BASE_PORT",
    "DISCRETE",
    "GIMBAL_EXTRA_S",
    "HOLDING_MODES",
    "KEEP_SAMPLES",
    "LISTEN_SCHEMES",
    "MANUAL_MODES",
    "MAV_STATE_CRITICAL",
    "POSITION_STREAM",
    "PX4_MAIN_MODE_OFFBOARD",
    "REPORTS_KEEP",
    "STAMPED",
    "STATUS_TEXT_KEEP",
    "STREAMS",
    "TAKEOFF_ALT_TEXT",
    "WAKES",
    "WILDCARD_HOST",
    "CameraControl",
    "CameraLink",
    "DirectOffboard",
    "FleetConfig",
    "LinkFactory",
    "Listener",
    "PackedSetpoint",
    "PoseHistory",
    "ReadThrough",
    "Report",
    "ReportWatch",
    "SetpointSender",
    "TelemetrySnapshot",
    "Vehicle",
    "VehicleConfig",
    "VehicleLink",
    "VehicleTelemetry",
    "announced_takeoff_alt_m",
    "call_blocking",
    "default_fleet",
    "destroy_plugin",
    "discover_autopilot",
    "endpoint_key",
    "ensure_thread_pool",
    "forget_mavsdk",
    "keep_plugin",
    "leave_offboard_on_ground",
    "mavsdk_link",
    "new_mavsdk",
    "pack",
    "route_mavsdk_logs",
    "same_endpoint",
]

_LAZY = {
    "DEFAULT_BASE_PORT": "fleet.link.config",
    "DISCRETE": "fleet.link.telemetry",
    "GIMBAL_EXTRA_S": "fleet.link.camera",
    "HOLDING_MODES": "fleet.link.px4_rules",
    "KEEP_SAMPLES": "fleet.link.pose_history",
    "LISTEN_SCHEMES": "fleet.link.config",
    "MANUAL_MODES": "fleet.link.px4_rules",
    "MAV_STATE_CRITICAL": "fleet.link.telemetry",
    "POSITION_STREAM": "fleet.link.report_watch",
    "PX4_MAIN_MODE_OFFBOARD": "fleet.link.telemetry",
    "REPORTS_KEEP": "fleet.link.report_watch",
    "STAMPED": "fleet.link.report_watch",
    "STATUS_TEXT_KEEP": "fleet.link.telemetry",
    "STREAMS": "fleet.link.telemetry",
    "TAKEOFF_ALT_TEXT": "fleet.link.px4_rules",
    "WAKES": "fleet.link.telemetry",
    "WILDCARD_HOST": "fleet.link.config",
    "CameraControl": "fleet.link.camera",
    "CameraLink": "fleet.link.protocol",
    "DirectOffboard": "fleet.link.offboard_direct",
    "FleetConfig": "fleet.link.config",
    "LinkFactory": "fleet.link.protocol",
    "Listener": "fleet.link.telemetry",
    "PackedSetpoint": "fleet.link.offboard_direct",
    "PoseHistory": "fleet.link.pose_history",
    "ReadThrough": "fleet.link.telemetry",
    "Report": "fleet.link.report_watch",
    "ReportWatch": "fleet.link.report_watch",
    "SetpointSender": "fleet.link.setpoint_send",
    "TelemetrySnapshot": "fleet.link.telemetry",
    "Vehicle": "fleet.link.vehicle",
    "VehicleConfig": "fleet.link.config",
    "VehicleLink": "fleet.link.protocol",
    "VehicleTelemetry": "fleet.link.telemetry",
    "announced_takeoff_alt_m": "fleet.link.px4_rules",
    "call_blocking": "fleet.link.mavsdk_runtime",
    "default_fleet": "fleet.link.config",
    "destroy_plugin": "fleet.link.mavsdk_runtime",
    "discover_autopilot": "fleet.link.discovery",
    "endpoint_key": "fleet.link.config",
    "ensure_thread_pool": "fleet.link.mavsdk_runtime",
    "forget_mavsdk": "fleet.link.mavsdk_runtime",
    "keep_plugin": "fleet.link.mavsdk_runtime",
    "leave_offboard_on_ground": "fleet.link.px4_rules",
    "mavsdk_link": "fleet.link.vehicle",
    "new_mavsdk": "fleet.link.mavsdk_runtime",
    "pack": "fleet.link.offboard_direct",
    "route_mavsdk_logs": "fleet.link.mavsdk_runtime",
    "same_endpoint": "fleet.link.config",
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
