"""The simulated battery, one of two profiles (SimParams.battery_profile).

- "realistic" (default): drains ``battery_drain_pct_s`` per second while armed (hover), plus
  ``battery_drain_speed_pct_s`` per m/s of speed; nothing while disarmed. A mission lasts about
  half an hour, and the battery failsafes (BAT_LOW_THR / BAT_CRIT_THR / BAT_EMERGEN_THR) fire
  when a long flight or the ``low_battery`` fault takes it there. Voltage follows a 4S LiPo
  curve from 16.8 V (full) to 14.0 V (empty).
- "sih": PX4 SIH's battery simulator as measured: 100 % -> 50 % in 30 s while armed, then it
  holds at 50 % (so it never reaches a failsafe threshold by itself); after disarm it refills to
  100 % within 8 s. 16.2 V full, 15.3 V at 50 %; current reported as -1 A ("not measured").
  A charge set below 50 % (the ``low_battery`` fault) stays there while armed.
"""

from __future__ import annotations

from fleet.params import SimParams

CELLS = 4
SIH_DRAIN_PCT_S = 50.0 / 30.0
SIH_MIN_PCT = 50.0
SIH_REFILL_PCT_S = 50.0 / 8.0


class Battery:
    def __init__(self, params: SimParams, pct: float = 100.0) -> None:
        self._params = params
        self.sih = params.battery_profile == "sih"
        self.remaining_pct = pct

    def step(self, dt: float, armed: bool, speed_mps: float) -> None:
        if self.sih:
            if armed:
                if self.remaining_pct > SIH_MIN_PCT:
                    self.remaining_pct = max(SIH_MIN_PCT,
                                             self.remaining_pct - SIH_DRAIN_PCT_S * dt)
            else:
                self.remaining_pct = min(100.0, self.remaining_pct + SIH_REFILL_PCT_S * dt)
            return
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
        if self.sih:
            return 14.4 + 1.8 * self.remaining_pct / 100.0
        cell = 3.5 + 0.7 * (self.remaining_pct / 100.0)
        return CELLS * cell

    def current_a(self, armed: bool) -> float:
        if self.sih:
            return -1.0
        return 18.0 if armed else 0.5
