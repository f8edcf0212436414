"""The memo of ``ReconState.marginal_gain`` (planner.recon.reconstructability): the h increase
per point of one position's visible set, remembered until the state changes.

The photos tried at one position (one per gimbal pitch, planner.traj.refit.mid_captures) share
most of their points, so each point's h increase (``_delta_h``: the pair terms of eq. 1-4 of a
view at that position with the point's stored observations) is computed once. Each point's value
is computed from its own pairs only, so a remembered value is what one fresh ``_delta_h`` call
gives; the memo is keyed by the state's version (a new number at every commit, rollback and
copy) and by the ``VisibleSet`` object, so it is never read for another state or position.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from planner.arrays import FloatArray, IntArray
from planner.recon.visibility import VisibleSet


class GainMemo:
    """h increase per row of the last ``VisibleSet`` (NaN: not computed yet)."""

    def __init__(self) -> None:
        self._key: tuple[int, VisibleSet] | None = None
        self._store: FloatArray = np.zeros(0)

    def clear(self) -> None:
        """Forget everything (the next call computes afresh)."""
        self._key = None

    def delta_h(self, version: int, vs: VisibleSet, rows: IntArray,
                compute: Callable[[IntArray], FloatArray]) -> FloatArray:
        """(len(rows),) h increase of the points ``vs.indices[rows]`` for the state numbered
        ``version``; ``compute(missing_rows)`` gives those not remembered yet."""
        key = self._key
        if key is None or key[0] != version or key[1] is not vs:
            self._key = (version, vs)
            self._store = np.full(vs.size, np.nan)
        store = self._store
        miss = rows[np.isnan(store[rows])]
        if miss.size:
            store[miss] = compute(miss)
        return store[rows]
