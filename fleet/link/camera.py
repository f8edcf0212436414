"""A vehicle's camera and gimbal over MAVSDK (the ``CameraLink`` of ``fleet.link.vehicle.Vehicle``).

The gimbal is pointed with MAVSDK Gimbal ``set_angles`` (pitch, yaw following the vehicle), the
camera triggered with MAVSDK Camera ``take_photo``. A vehicle configured without a camera, or on
which no camera is discovered within the setup timeout, gets a "virtual" camera: captures are
recorded, nothing is triggered (fleet.mission.captures).
"""

from __future__ import annotations

import asyncio
import contextlib
import math
from typing import Any, Protocol

from mavsdk.plugins.camera import Camera
from mavsdk.plugins.gimbal import Gimbal, GimbalMode, SendMode

from fleet.link.config import VehicleConfig
from fleet.link.mavsdk_runtime import call_blocking, destroy_plugin, keep_plugin
from fleet.stream.waits import wait_for_condition

#: how much longer than the camera the gimbal may take to be discovered (s)
GIMBAL_EXTRA_S = 2.0


class _MavsdkVehicle(Protocol):
    @property
    def config(self) -> VehicleConfig: ...

    @property
    def system_handle(self) -> Any: ...


async def _first_listed(plugin: Any, stream: str, field: str, timeout_s: float) -> list[Any]:
    """The first non-empty ``plugin.<stream>().<field>`` (MAVSDK's camera or gimbal list): read
    now and again at every update of its subscription (``subscribe_<stream>``, released on
    return); empty after ``timeout_s``."""
    loop = asyncio.get_running_loop()
    changed = asyncio.Event()
    found: list[Any] = []

    def on_update(_value: Any, _ud: Any) -> None:  # MAVSDK's thread
        with contextlib.suppress(RuntimeError):  # the loop closed
            loop.call_soon_threadsafe(changed.set)

    def listed() -> bool:
        with contextlib.suppress(Exception):  # not answered yet
            found[:] = list(getattr(getattr(plugin, stream)(), field))
        return bool(found)

    handle = getattr(plugin, f"subscribe_{stream}")(on_update)
    try:
        await wait_for_condition(listed, changed, timeout_s)
    finally:
        getattr(plugin, f"unsubscribe_{stream}")(handle)
    return found


class CameraControl:
    """One vehicle's camera and gimbal, or a virtual camera."""

    def __init__(self, vehicle: _MavsdkVehicle) -> None:
        self.vehicle = vehicle
        self.camera: Camera | None = None
        self.gimbal: Gimbal | None = None
        self.camera_id = 0
        self.gimbal_id = 0
        self.virtual = True
        self.reason = "not set up"

    async def setup(self, timeout_s: float = 5.0) -> None:
        v = self.vehicle
        if not v.config.has_camera:
            self.reason = "configured without a camera"
            return
        raw = v.system_handle
        if raw is None:
            self.reason = "not connected"
            return
        self.camera = keep_plugin(Camera(raw))
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        cams = await _first_listed(self.camera, "camera_list", "cameras", timeout_s)
        if cams:
            self.camera_id = int(cams[0].component_id)
            self.virtual = False
        if self.virtual:
            # MAVSDK's camera plugin polls a vehicle without a camera every 5 s: release it
            self.reason = f"no camera discovered within {timeout_s:.0f} s"
            self.close()
            return
        self.reason = f"camera component {self.camera_id}"
        self.gimbal = keep_plugin(Gimbal(raw))
        gimbals = await _first_listed(self.gimbal, "gimbal_list", "gimbals",
                                      max(0.0, deadline + GIMBAL_EXTRA_S - loop.time()))
        if gimbals:
            self.gimbal_id = int(gimbals[0].gimbal_id)

    async def point(self, pitch_rad: float, timeout_s: float) -> str:
        if self.virtual or self.gimbal is None:
            return "virtual"
        gim = self.gimbal
        deg = math.degrees(pitch_rad)
        fn = lambda: gim.set_angles(self.gimbal_id, 0.0, deg, 0.0,  # noqa: E731
                                    GimbalMode.YAW_FOLLOW, SendMode.ONCE)
        try:
            await call_blocking(fn, timeout_s, "mavsdk-gimbal")
            return "ok"
        except Exception as err:
            return f"gimbal: {err or type(err).__name__}"

    async def trigger(self, timeout_s: float) -> tuple[bool, str]:
        if self.virtual or self.camera is None:
            return True, "virtual"
        cam = self.camera
        try:
            await call_blocking(lambda: cam.take_photo(self.camera_id), timeout_s,
                                "mavsdk-camera")
            return True, "ok"
        except Exception as err:
            return False, f"camera: {err or type(err).__name__}"

    def close(self) -> None:
        for p in (self.camera, self.gimbal):
            if p is not None:
                with contextlib.suppress(Exception):
                    destroy_plugin(p)  # explicitly, never by the collector (mavsdk_runtime)
        self.camera = self.gimbal = None
