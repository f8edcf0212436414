"""The last seconds of a vehicle's LOCAL_POSITION_NED samples, and the pose at a given time.

A virtual capture (no camera: PX4 SIH) fires at its planned time; the loop that records it runs
later (on a loaded machine 70-150 ms later, measured: docs/benchmarks.md), so the pose it would
read then is the pose at the wrong time. ``PoseHistory.at(t_s)`` gives the pose at ``t_s``
from the samples around it: linear interpolation between the two samples that bracket ``t_s``
(arrival times on the link's clock; at 30 Hz and 1.5 m/s^2 the interpolation error is below
1 mm), or, past the newest sample and at most ``max_extrapolation_s`` after it, that sample
moved on by its own velocity. Older than the oldest kept sample, or further ahead: None.

``add`` is called from MAVSDK's callback thread, ``at`` from the event loop: a deque's append
and a copy of it are atomic under the GIL; ``at`` works on the copy.
"""

from __future__ import annotations

import itertools
from collections import deque
from typing import Any

import numpy as np

KEEP_SAMPLES = 90  # 3 s at PX4's 30 Hz LOCAL_POSITION_NED


def _pv(value: Any) -> tuple[np.ndarray, np.ndarray]:
    p, v = value.position, value.velocity
    return (np.array([p.north_m, p.east_m, p.down_m]),
            np.array([v.north_m_s, v.east_m_s, v.down_m_s]))


class PoseHistory:
    """(arrival time, PositionVelocityNed) samples, newest last (see the module docstring)."""

    def __init__(self, keep: int = KEEP_SAMPLES, max_extrapolation_s: float = 0.1) -> None:
        self._samples: deque[tuple[float, Any]] = deque(maxlen=keep)
        self.max_extrapolation_s = max_extrapolation_s

    def add(self, t_s: float, value: Any) -> None:
        self._samples.append((t_s, value))

    def at(self, t_s: float) -> tuple[np.ndarray, np.ndarray] | None:
        """Position and velocity (vehicle NED, m and m/s) at ``t_s``, or None."""
        samples = list(self._samples)
        if not samples or t_s < samples[0][0]:
            return None
        for (t0, v0), (t1, v1) in itertools.pairwise(samples):
            if t0 <= t_s <= t1:
                (p0, w0), (p1, w1) = _pv(v0), _pv(v1)
                u = 0.0 if t1 <= t0 else (t_s - t0) / (t1 - t0)
                return p0 + u * (p1 - p0), w0 + u * (w1 - w0)
        t_last, last = samples[-1]
        if t_s - t_last > self.max_extrapolation_s:
            return None
        p, v = _pv(last)
        return p + v * (t_s - t_last), v
