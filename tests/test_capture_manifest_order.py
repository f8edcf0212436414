"""The capture manifest reaches its record in index order (fleet.mission.captures): two vehicles'
captures written by two worker threads could land swapped in captures.json (0, 1, 2, 3, 5, 4
on a loaded machine, tests/test_vt_daemon_recovery.py). Here the first row's write holds its
thread until the second row's write has started (or 0.5 s have passed): in order, the second
never starts before the first has finished, so the record holds 0 then 1."""

from __future__ import annotations

import asyncio
import threading
from dataclasses import dataclass
from typing import Any

import numpy as np

from fleet.mission.captures import _CaptureScheduler
from planner.params import GeoOrigin

#: how long the first row's write waits for the second row's to start (s)
WAIT_FOR_SECOND_S = 0.5


@dataclass
class _Capture:
    t_s: float
    pos_enu: Any
    yaw_rad: float = 0.0
    gimbal_pitch_rad: float = -0.5


class _Vehicle:
    def __init__(self, vid: str) -> None:
        self.id = vid
        self.yaw_rad = 0.0

    def now_s(self) -> float:
        return 10.0

    def age_s(self, name: str) -> float:
        return 0.0

    def lla(self) -> tuple[float, float, float]:
        return (47.4, 8.5, 500.0)

    def pos_vel_enu(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([1.0, 2.0, 10.0]), np.zeros(3)


class _Camera:
    virtual = False
    reason = "test"

    async def trigger(self, timeout_s: float) -> tuple[bool, str]:
        return True, "ok"


def test_two_vehicles_rows_are_recorded_in_index_order() -> None:
    recorded: list[int] = []
    second_started = threading.Event()

    def record(row: dict[str, Any]) -> None:
        if row["index"] == 0:
            second_started.wait(WAIT_FOR_SECOND_S)
        else:
            second_started.set()
        recorded.append(int(row["index"]))

    sched = _CaptureScheduler(GeoOrigin(), {"uav1": _Camera(), "uav2": _Camera()},  # type: ignore[dict-item]
                              record=record)
    for vid in ("uav1", "uav2"):
        sched.add_vehicle(vid, [_Capture(10.0, [1.0, 2.0, 10.0])])

    async def both() -> None:
        async with asyncio.TaskGroup() as tg:
            for vid in ("uav1", "uav2"):
                tg.create_task(sched.run_action(_Vehicle(vid), "trigger", 0, 10.0))  # type: ignore[arg-type]

    asyncio.run(both())
    assert [r["index"] for r in sched.manifest] == [0, 1]
    assert recorded == [0, 1]
    assert sched.taken == 2
