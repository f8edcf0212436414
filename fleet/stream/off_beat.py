"""The event loop's periodic work placed between the setpoint thread's deadlines.

When the setpoint thread (fleet.stream.ticker) wakes while the event loop runs Python, it waits
for the GIL: the switch interval, then the loop's next check. Measured with bench/gil_probe.py on
the simulated fleet (20 Hz, load 8): in the ticks woken more than 0.15 ms late the event loop
was, far more often than in the others, inside the safety monitor's check, the plan's position
now and the separation maths (numpy), i.e. the monitor loop, whose ``asyncio.sleep(period)``
drifts across the setpoint deadlines and meets them again and again.

``OffBeat`` knows the stream's deadline grid (``t0_s + k * period_s``, set while the stream
runs, ``start`` / ``stop``) and ``sleep(period_s, last_s)`` sleeps to the first point half way
between two deadlines at or after ``last_s + period_s``: a loop task at the stream's rate then
runs at the middle of every setpoint period (and one at a lower rate at the middle of some).
The loop's own beat (fleet.mission.fleet_mission) ticks a quarter period after each deadline
(``BEAT_PHASE``), ahead of the heavier monitor at the mid-point. A
task behind by more than its period starts again from now (no burst). Without a grid (no
setpoint thread: virtual time, setpoints on the loop) it is ``asyncio.sleep(period_s)`` from
the time source, as before.
"""

from __future__ import annotations

import asyncio
import math

from fleet.stream.time_source import TimeSource

_ROUNDING = 1e-6  # periods
MID_PERIOD = 0.5  # the monitor, the telemetry records, the bench's sampler: half way
#: the loop's beat (dead-man, captures due: little work) a quarter period after a deadline, so
#: it does not queue behind the monitor's numpy at the mid-point
BEAT_PHASE = 0.25


class OffBeat:
    """Sleeps of the loop's periodic tasks between the setpoint deadlines (module docstring)."""

    def __init__(self, time_source: TimeSource) -> None:
        self.time_source = time_source
        self.grid: tuple[float, float] | None = None  # (t0_s, period_s) while streaming

    def start(self, t0_s: float, period_s: float) -> None:
        if period_s <= 0:
            raise ValueError(f"stream period must be positive, got {period_s}")
        self.grid = (t0_s, period_s)

    def stop(self) -> None:
        self.grid = None

    def next_after(self, t_s: float, phase: float = MID_PERIOD) -> float:
        """The first point ``phase`` (a fraction of the period) after a stream deadline at or
        after ``t_s`` (``t_s`` itself without a grid)."""
        grid = self.grid
        if grid is None:
            return t_s
        t0, p = grid
        # a target on such a point up to rounding error is that point, not the next one
        return t0 + (math.ceil((t_s - t0) / p - phase - _ROUNDING) + phase) * p

    async def sleep(self, period_s: float, last_s: float | None,
                    phase: float = MID_PERIOD) -> float:
        """Sleep one ``period_s`` after ``last_s`` (the value the previous call returned; None:
        from now), moved to the next point ``phase`` after a deadline; the time slept to."""
        src = self.time_source
        if self.grid is None:
            await asyncio.sleep(period_s)
            return src.now()
        now = src.now()
        target = now if last_s is None or now - (last_s + period_s) > period_s \
            else last_s + period_s
        wake = self.next_after(target, phase)
        await src.sleep_until(wake)
        return wake
