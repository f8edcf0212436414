"""A battery that drains with flight.

Drain is deterministic: ``battery_drain_pct_s`` per second while armed (hover), plus
``battery_drain_speed_pct_s`` per m/s of speed; nothing while disarmed (PX4 SIH drains only while
armed, and much faster; ours lasts about half an hour so that missions are not cut short).
Voltage follows a 4S LiPo curve from 16.8 V (full) to 14.0 V (empty).
"""

from __future__ import annotations

from planner.params import SimParams

CELLS = 4


class Battery:
    def __init__(self, params: SimParams, pct: float = 100.0) -> None:
        self._params = params
        self.remaining_pct = pct

    def step(self, dt: float, armed: bool, speed_mps: float) -> None:
        if not armed:
            return
        p = self._params
        drain = p.battery_drain_pct_s + p.battery_drain_speed_pct_s * speed_mps
        self.remaining_pct = max(0.0, self.remaining_pct - drain * dt)

    def set_pct(self, pct: float) -> None:
        if not 0.0 <= pct <= 100.0:
            raise ValueError(f"battery percentage must be 0..100, got {pct}")
        self.remaining_pct = pct

    @property
    def voltage_v(self) -> float:
        cell = 3.5 + 0.7 * (self.remaining_pct / 100.0)
        return CELLS * cell

    def current_a(self, armed: bool) -> float:
        return 18.0 if armed else 0.5
