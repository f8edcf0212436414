"""Spatial binning of the surface samples for planner.recon.visibility's range query: which
samples can lie within d_max of a position (moved out of visibility.py; its block of cells per
grid cell is now remembered, thread-safe, for the cells asked for last).
"""

from __future__ import annotations

import threading
from collections import OrderedDict

import numpy as np

from planner.arrays import FloatArray, IntArray

NEAR_CELLS = 256  # grid cells whose candidate samples ``near_samples`` keeps


class SampleGrid:
    """Samples (n, 3) metres ENU binned into cubes of side d_max / subdivision. A range query
    reads the block of cells around the position's cell that can hold a point within d_max
    (``block``: with subdivision 3, 335 of the 7 x 7 x 7 cells, 12.4 (d_max / 3)^3 against
    27 d_max^3 for 3 x 3 x 3 d_max cubes: under half the distance tests)."""

    def __init__(self, points: FloatArray, d_max_m: float, subdivision: int) -> None:
        self.cell_m = max(d_max_m, 1e-6) / subdivision
        r = subdivision
        # per (di, dj): the largest |dk| whose cell can still be within d_max of the centre cell
        # (nearest points: (|d| - 1) cells apart along each axis)
        self.block: list[tuple[int, int, int]] = []
        for di in range(-r, r + 1):
            for dj in range(-r, r + 1):
                g2 = max(abs(di) - 1, 0) ** 2 + max(abs(dj) - 1, 0) ** 2
                if g2 > r * r:
                    continue
                kmax = 0
                while kmax < r and g2 + kmax**2 <= r * r:
                    kmax += 1
                self.block.append((di, dj, kmax))
        self._near: OrderedDict[tuple[int, int, int], IntArray] = OrderedDict()
        self._lock = threading.Lock()  # visibility's ray casts may run in threads
        if len(points) == 0:
            self.lo = np.zeros(3)
            self.dims = np.ones(3, dtype=np.int64)
            self.order = np.zeros(0, dtype=np.int64)
            self.cell_start = np.zeros(2, dtype=np.int64)
            return
        lo = points.min(axis=0)
        ijk = np.floor((points - lo) / self.cell_m).astype(np.int64)
        dims = ijk.max(axis=0) + 1
        lin = (ijk[:, 0] * dims[1] + ijk[:, 1]) * dims[2] + ijk[:, 2]
        self.lo = lo
        self.dims = dims
        self.order = np.argsort(lin, kind="stable")
        counts = np.bincount(lin, minlength=int(np.prod(dims)))
        self.cell_start = np.concatenate([[0], np.cumsum(counts)])

    def cells_of(self, positions: FloatArray) -> IntArray:
        """(m, 3) int64 cell indices of positions (m, 3) (may be outside the grid)."""
        return np.floor((positions - self.lo) / self.cell_m).astype(np.int64)

    def near_samples(self, cell_ijk: IntArray) -> IntArray:
        """Sample indices (read-only) in the block of cells around ``cell_ijk`` (may be outside)
        that can hold a point within d_max of a position in that cell; the arrays of the last
        ``NEAR_CELLS`` cells are remembered (a search asks for the same few cells again and
        again)."""
        key = (int(cell_ijk[0]), int(cell_ijk[1]), int(cell_ijk[2]))
        with self._lock:
            hit = self._near.get(key)
            if hit is not None:
                self._near.move_to_end(key)
                return hit
        near = self.near_samples_of(cell_ijk)
        near.setflags(write=False)
        with self._lock:
            self._near[key] = near
            if len(self._near) > NEAR_CELLS:
                self._near.popitem(last=False)
        return near

    def near_samples_of(self, cell_ijk: IntArray) -> IntArray:
        """``near_samples`` computed (not remembered)."""
        dims = self.dims
        parts = []
        ci, cj, ck = (int(v) for v in cell_ijk)
        for di, dj, kmax in self.block:
            i, j = ci + di, cj + dj
            if i < 0 or i >= dims[0] or j < 0 or j >= dims[1]:
                continue
            k0 = max(ck - kmax, 0)
            k1 = min(ck + kmax, dims[2] - 1)
            if k0 > k1:
                continue
            base = (i * dims[1] + j) * dims[2]
            a = self.cell_start[base + k0]
            b = self.cell_start[base + k1 + 1]
            if b > a:
                parts.append(self.order[a:b])
        if not parts:
            return np.zeros(0, dtype=np.int64)
        return np.concatenate(parts)


__all__ = ["NEAR_CELLS", "SampleGrid"]
