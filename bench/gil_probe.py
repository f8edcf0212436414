"""Which threads had the GIL when the setpoint thread woke late (bench/bench_fleet.py --gil-probe).

Once the woken setpoint thread holds the GIL no other thread runs Python, so every other
thread's innermost Python frame is where it was when it let the GIL go: a thread blocked in a
C call (``select``, a lock, ``time.sleep``) sits at that call site, the one that had to drop the
GIL for us sits somewhere in the middle of Python code. ``GilProbe.wrap(on_tick)`` snapshots
every thread's innermost frame (``sys._current_frames``) at each tick before the tick's own
work, and counts the frames separately for ticks woken later than ``late_s`` and for the
others; ``table()`` lists the frames most over-represented in the late ticks. Diagnosis only:
the snapshot (~50 us) delays the probed tick's sends, so figures of a probed run are not kept.
"""

from __future__ import annotations

import sys
import threading
from collections import Counter
from collections.abc import Callable
from typing import Any


class GilProbe:
    def __init__(self, late_s: float) -> None:
        self.late_s = late_s
        self.late: Counter[str] = Counter()
        self.on_time: Counter[str] = Counter()
        self.n_late = 0
        self.n_on_time = 0

    def _snapshot(self) -> list[str]:
        me = threading.get_ident()
        names = {t.ident: t.name for t in threading.enumerate()}
        out = []
        for ident, frame in sys._current_frames().items():
            if ident == me:
                continue
            code = frame.f_code
            out.append(f"{names.get(ident, '?')}: {code.co_name} "
                       f"({code.co_filename.rsplit('/', 1)[-1]}:{frame.f_lineno})")
        return out

    def wrap(self, on_tick: Callable[[Any], float | None]) -> Callable[[Any], float | None]:
        def probed(tick: Any) -> float | None:
            frames = self._snapshot()
            if tick.lateness_s > self.late_s:
                self.n_late += 1
                self.late.update(frames)
            else:
                self.n_on_time += 1
                self.on_time.update(frames)
            return on_tick(tick)
        return probed

    def table(self, top: int = 15) -> list[str]:
        """Frames by (share of late ticks) - (share of on-time ticks), largest first."""
        nl, no = max(1, self.n_late), max(1, self.n_on_time)
        keys = set(self.late) | set(self.on_time)
        rows = sorted(keys, key=lambda k: self.on_time[k] / no - self.late[k] / nl)[:top]
        return [f"{100 * self.late[k] / nl:5.1f} % of late vs {100 * self.on_time[k] / no:5.1f} % "
                f"of on-time ticks: {k}" for k in rows] + [
                f"({self.n_late} ticks later than {self.late_s * 1e3:.2f} ms, "
                f"{self.n_on_time} on time)"]
