"""The figures of a stream of ticks: wake-up lateness, per-tick work and send lateness.

``TickStats`` is kept by ``fleet.stream.clock.Clock`` for both kinds of ticks (event loop and
setpoint thread, fleet.stream.ticker); ``percentile`` is the nearest-rank percentile its
figures (and the benches, bench/bench_timer.py) use.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterable
from dataclasses import dataclass, field


def percentile(samples: Iterable[float], q: float) -> float:
    """The q-th percentile (nearest rank, 0 < q <= 100) of ``samples``; 0 for none."""
    data = sorted(samples)
    if not data:
        return 0.0
    return data[min(len(data) - 1, max(0, math.ceil(q / 100.0 * len(data)) - 1))]


@dataclass
class TickStats:
    """Lateness of every tick (a bounded window of samples for percentiles)."""

    ticks: int = 0
    late: int = 0
    skipped: int = 0
    max_lateness_s: float = 0.0
    max_work_s: float = 0.0  # CPU time (this thread) the consumer spent in one tick
    # send lateness: the tick's setpoints handed to the link (all of them), after the deadline
    max_sent_lateness_s: float = 0.0
    samples_s: deque[float] = field(default_factory=lambda: deque(maxlen=200_000))
    work_samples_s: deque[float] = field(default_factory=lambda: deque(maxlen=200_000))
    sent_samples_s: deque[float] = field(default_factory=lambda: deque(maxlen=200_000))
    # the deadline (TimeSource seconds) of each wake-up / send sample, same order: the bench
    # pairs them with a floor timer ticking at the same deadlines (bench/bench_timer.py)
    deadline_samples_s: deque[float] = field(default_factory=lambda: deque(maxlen=200_000))
    sent_deadline_samples_s: deque[float] = field(default_factory=lambda: deque(maxlen=200_000))

    def percentile_s(self, q: float, work: bool = False, sent: bool = False) -> float:
        """Percentile of the wake-up lateness (with ``work``: of the per-tick work time; with
        ``sent``: of the send lateness, ticks whose consumer reported a send time only)."""
        return percentile(self.work_samples_s if work else self.sent_samples_s if sent
                          else self.samples_s, q)

    def as_dict(self) -> dict[str, float]:
        return {"ticks": self.ticks, "late": self.late, "skipped": self.skipped,
                "max_lateness_s": self.max_lateness_s,
                "p99_lateness_s": self.percentile_s(99.0),
                "max_work_s": self.max_work_s, "p99_work_s": self.percentile_s(99.0, True),
                "max_sent_lateness_s": self.max_sent_lateness_s,
                "p99_sent_lateness_s": self.percentile_s(99.0, sent=True)}
