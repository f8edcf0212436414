"""The cyclic garbage collector's view of the objects that exist before a planning call:
``FrozenBefore`` (issue 13 part 2, planning time).

A planning call allocates millions of small objects (arrays, tuples, steps), so the collector
runs some two hundred times in a town plan, and each of its full collections walks every
tracked object of the process: the interpreter's, numpy's, scipy's and numba's (about 150 000
after the imports), which the plan never frees. ``gc.freeze`` moves the objects that exist when
it is called into a permanent generation the collector does not walk; ``gc.unfreeze`` puts them
back in the oldest generation. Measured on town (2026-12-25, load 14, docs/benchmarks.md
"Planning time V"): the collector's time in the call 0.28-0.33 s frozen against 0.78 s, the
objects it walks at the end 82 000 against 154 000. Nothing the plan computes depends on when
the collector runs (the planner holds no weak references or finalisers that feed a value), so
the plan is the same.

Counted like the gain worker's switch interval (planner.search.gain_ahead): overlapping planning
calls (a daemon's threads) freeze once, and the last to end unfreezes; a garbage cycle among the
frozen objects is collected after that.
"""

from __future__ import annotations

import gc
import threading
from types import TracebackType


class _Freezer:
    """``gc.freeze`` while at least one holder is in, ``gc.unfreeze`` when the last leaves."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._holders = 0

    def enter(self) -> None:
        with self._lock:
            if self._holders == 0:
                gc.freeze()
            self._holders += 1

    def leave(self) -> None:
        with self._lock:
            self._holders -= 1
            if self._holders == 0:
                gc.unfreeze()


_FREEZER = _Freezer()


class FrozenBefore:
    """A context manager: the objects that exist on entry are frozen (``gc.freeze``) until the
    last overlapping holder exits (see the module docstring)."""

    def __enter__(self) -> FrozenBefore:
        _FREEZER.enter()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        _FREEZER.leave()


__all__ = ["FrozenBefore"]
