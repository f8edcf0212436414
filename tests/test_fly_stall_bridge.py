"""A short ground-process stall does not freeze the setpoints (issue 11).

Before: while the event loop was blocked for less than ``deadman_stall_s`` MAVSDK re-sent the
last setpoint, frozen in time (its velocity feed-forward included): PX4 flew on and its position
loop pulled back towards the frozen position, so the vehicle braked and fell behind the plan
(+0.31 m tracking error after a 200 ms stall on PX4 SIH). Now the dead-man thread sends fresh
setpoints itself while the loop is late, and stops at a trip (the Hold) or the loop's next beat.
"""

from __future__ import annotations

import threading
import time
from typing import Any

import numpy as np
import pytest

from fleet.mission import FleetMission
from fleet.safety import DeadMan
from fleet.stream import FakeTime


class _Held:
    id = "uav1"

    def __init__(self) -> None:
        self.holds = 0

    def emergency_hold_blocking(self) -> str:
        self.holds += 1
        return "hold ok"


def test_bridge_rounds_only_while_the_loop_is_late_and_never_after_a_trip() -> None:
    ft = FakeTime(0.0)
    rounds: list[float] = []
    dm = DeadMan([_Held()], stall_s=0.5, poll_s=3600.0, time_fn=ft.now,
                 bridge=lambda: rounds.append(ft.now()), bridge_after_s=0.075,
                 bridge_period_s=0.05)
    assert not dm.bridge_if_late()  # not armed
    dm.arm()
    ft.advance(0.05)
    assert not dm.bridge_if_late()  # on time
    ft.advance(0.03)  # 80 ms since the beat
    assert dm.bridge_if_late() and rounds == [0.08]
    ft.advance(0.01)
    assert not dm.bridge_if_late()  # one round per period
    ft.advance(0.04)
    assert dm.bridge_if_late() and len(rounds) == 2
    assert dm.beat() and not dm.tripped  # the loop is back: a late tick, not a stall
    ft.advance(0.05)
    assert not dm.bridge_if_late() and len(rounds) == 2
    ft.advance(0.5)  # now a stall: no bridge past stall_s, the trip (Hold) instead
    assert not dm.bridge_if_late()
    assert dm.check() and dm.tripped
    assert not dm.bridge_if_late() and len(rounds) == 2 and dm.bridged == 2
    off = DeadMan([_Held()], stall_s=0.5, time_fn=ft.now, bridge=lambda: rounds.append(0.0),
                  bridge_after_s=0.0)
    off.arm()
    ft.advance(0.3)
    assert not off.bridge_if_late()  # 0: off


class SetpointSpy:
    """Records (monotonic time, position NED) of every setpoint a simulated vehicle receives."""

    def __init__(self, ap: Any) -> None:
        self.got: list[tuple[float, np.ndarray]] = []
        self._lock = threading.Lock()
        self._orig = ap.on_setpoint
        ap.on_setpoint = self._on

    def _on(self, sp: Any) -> None:
        with self._lock:
            self.got.append((time.monotonic(), np.array(sp.pos_ned, dtype=float)))
        self._orig(sp)

    def between(self, t0: float, t1: float) -> list[np.ndarray]:
        with self._lock:
            return [p for t, p in self.got if t0 < t < t1]


def short_stall_moves_setpoints(m: FleetMission, spy: SetpointSpy) -> None:
    """Block the event loop (GIL free) for less than ``deadman_stall_s``; the vehicle must
    receive setpoints that move on along the plan meanwhile (MAVSDK alone re-sends one frozen
    setpoint) and the mission must go on (no dead-man trip). Called from the loop while the
    vehicle flies its plan (tests/test_fly_faults.py)."""
    bridged0 = m.deadman.bridged
    t0 = time.monotonic()
    time.sleep(0.6 * m.tol.deadman_stall_s)  # the event loop blocks
    t1 = time.monotonic()
    during = spy.between(t0 + 2.0 / m.tol.setpoint_rate_hz, t1)
    assert len(during) >= 2, len(during)
    moved = max(float(np.linalg.norm(p - during[0])) for p in during)
    # MAVSDK's re-send repeats one setpoint bit for bit: frozen is exactly 0
    assert moved > 1e-3, f"setpoints frozen during the stall ({moved:.4f} m)"
    assert m.deadman.bridged >= bridged0 + 2, m.deadman.bridged
    assert not m.deadman.tripped


def test_stream_rounds_stop_at_a_trip_and_count_the_loops_late_ones() -> None:
    """The setpoint thread's rounds (DeadMan.stream_round): sent while the loop beats or is
    only late, counted as bridged past ``bridge_after_s``; the first round after a loop gap of
    ``stall_s`` trips instead of sending, and none is sent until ``reset()``."""
    ft = FakeTime(0.0)
    sent: list[float] = []
    held = _Held()
    dm = DeadMan([held], stall_s=0.5, poll_s=3600.0, time_fn=ft.now, bridge_after_s=0.075)
    assert dm.stream_round(lambda: sent.append(ft.now()))  # not armed: streams (takeoff)
    dm.arm()
    for _ in range(3):
        ft.advance(0.05)
        assert dm.beat() and dm.stream_round(lambda: sent.append(ft.now()))
    assert dm.bridged == 0 and len(sent) == 4
    for _ in range(8):  # the loop stalls; the thread goes on for 0.4 s
        ft.advance(0.05)
        assert dm.stream_round(lambda: sent.append(ft.now()))
    assert dm.bridged == 7 and len(sent) == 12 and not dm.tripped  # 0.05 s: not yet late
    ft.advance(0.15)
    assert not dm.stream_round(lambda: sent.append(ft.now()))  # 0.55 s: trips, sends nothing
    assert dm.tripped and dm.trip_stall_start_s == pytest.approx(0.15) and len(sent) == 12
    ft.advance(0.05)
    assert not dm.beat()
    assert not dm.stream_round(lambda: sent.append(ft.now())) and len(sent) == 12
    dm.reset()
    assert dm.stream_round(lambda: sent.append(ft.now())) and len(sent) == 13
