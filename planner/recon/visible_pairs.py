"""The batch pass of delta(s, v) (planner.recon.visibility): every (position, sample) pair that
passes the direction-independent tests 1 to 3 (distance <= d_max, incidence under the camera's
maximum, segment not blocked by the mesh), for many positions at once.

``Visibility`` owns one ``VisiblePairs`` and keeps what it finds (its caches, its table of
precomputed positions); this module only computes. The range query reads a ``SampleGrid`` of the
samples and tests the pairs compiled (planner.recon.compiled_range: the same pairs in the same
order as its numpy twin); the occlusion test is ``Occlusion.blocked`` (embree), batched about
``ray_batch`` rays at a time so memory stays bounded for any number of positions.
"""

from __future__ import annotations

import itertools
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from planner.arrays import FloatArray, Int32Array, IntArray
from planner.recon.occlusion import Occlusion
from planner.recon.sample_grid import SampleGrid

# below this many positions per thread a batch is computed in the calling thread (the thread
# hand-off costs more than it saves)
_MIN_POSITIONS_PER_THREAD = 16
# a group's positions are tested against its near samples in chunks of about this many pairs
# (the compiled range test's output buffers: planner.recon.compiled_range)
_GROUP_TEMP_ELEMENTS = 1_000_000


class VisiblePairs:
    """The pairs passing tests 1 to 3 of delta for one sample set and one mesh.

    points, normals: (n, 3) float64 samples and unit outward normals (metres, plan ENU);
    targets: (n, 3) the ray end points (each sample moved ``normal_offset_m`` off the surface);
    d_max_m: the camera's range; cos_min: cos of the maximum incidence angle; occlusion: the
    mesh's ray engine; grid_subdivision (>= 1): the range query's cells per d_max; ray_batch:
    rays per occlusion call; workers (>= 1): threads a large batch is split over.
    """

    def __init__(
        self,
        points: FloatArray,
        normals: FloatArray,
        targets: FloatArray,
        d_max_m: float,
        cos_min: float,
        occlusion: Occlusion,
        grid_subdivision: int,
        ray_batch: int,
        workers: int,
    ) -> None:
        if grid_subdivision < 1:
            raise ValueError("grid_subdivision must be >= 1")
        if workers < 1:
            raise ValueError("workers must be >= 1")
        # C-contiguous, aligned, writeable float64 once (the compiled range test's argument
        # type: planner.search.jit.kernel_array, without importing numba here)
        self.points = np.require(points, np.float64, ("C", "A", "W"))
        self.normals = np.require(normals, np.float64, ("C", "A", "W"))
        self.targets = np.require(targets, np.float64, ("C", "A", "W"))
        self.n_samples = int(points.shape[0])
        self.d_max_m = float(d_max_m)
        self.cos_min = float(cos_min)
        self._occ = occlusion
        self.ray_batch = int(ray_batch)
        self.workers = int(workers)
        self.pool: ThreadPoolExecutor | None = None  # made for the first batch split in threads
        self._grid = SampleGrid(points, self.d_max_m, int(grid_subdivision))

    def find(self, positions: FloatArray) -> tuple[Int32Array, Int32Array]:
        """All (position, sample) pairs of positions (m, 3) passing the distance, incidence and
        occlusion tests: (position index, sample index) int32 arrays, unordered.

        Positions are grouped by grid cell; the in-range pairs of a few groups are buffered and
        ray-cast in batches of about ``ray_batch``, keeping only the visible pairs (int32), so
        memory stays bounded for any number of positions. With ``workers`` > 1 the
        positions are split in that many parts computed in threads (numpy's loops and embree's
        ray casts release the GIL; every pair's test is the same, so the same pairs).
        """
        empty = np.zeros(0, dtype=np.int32)
        if self.n_samples == 0 or len(positions) == 0:
            return empty, empty
        n_parts = min(self.workers, len(positions) // _MIN_POSITIONS_PER_THREAD)
        if n_parts < 2:
            return self._serial(positions)
        if self.pool is None:
            self.pool = ThreadPoolExecutor(self.workers, thread_name_prefix="visibility")
        cuts = np.linspace(0, len(positions), n_parts + 1).round().astype(np.int64)
        parts = list(self.pool.map(self._serial,
                                   [positions[a:b] for a, b in itertools.pairwise(cuts)]))
        cand = np.concatenate([c + np.int32(a) for (c, _), a in zip(parts, cuts, strict=False)])
        return cand.astype(np.int32), np.concatenate([s for _, s in parts])

    def _serial(self, positions: FloatArray) -> tuple[Int32Array, Int32Array]:
        """``find`` in this thread."""
        from planner.recon.compiled_range import range_pairs  # numba: imported on first use

        empty = np.zeros(0, dtype=np.int32)
        if len(positions) == 0:
            return empty, empty
        ijk = self._grid.cells_of(positions)
        # group by cell: one int64 key per cell (np.unique over rows is slow on small batches;
        # the order of the groups does not matter, the pairs are unordered)
        span = ijk.max(axis=0) - ijk.min(axis=0) + 1
        rel = ijk - ijk.min(axis=0)
        lin = (rel[:, 0] * span[1] + rel[:, 1]) * span[2] + rel[:, 2]
        _, inverse = np.unique(lin, return_inverse=True)
        order = np.argsort(inverse, kind="stable")
        cuts = np.flatnonzero(np.diff(inverse[order])) + 1
        d2max = self.d_max_m**2
        buf_c: list[IntArray] = []
        buf_s: list[IntArray] = []
        n_buf = 0
        out_c: list[Int32Array] = []
        out_s: list[Int32Array] = []

        def flush() -> None:
            nonlocal n_buf
            if not buf_c:
                return
            cand, samp = np.concatenate(buf_c), np.concatenate(buf_s)
            buf_c.clear()
            buf_s.clear()
            n_buf = 0
            keep = ~self._occ.blocked_pairs(positions, cand, self.targets, samp)
            out_c.append(cand[keep].astype(np.int32))
            out_s.append(samp[keep].astype(np.int32))

        for g in np.split(order, cuts):
            near = self._grid.near_samples(ijk[g[0]])
            if near.size == 0:
                continue
            step = max(1, _GROUP_TEMP_ELEMENTS // near.size)  # (step * |near|) pair buffers
            for c0 in range(0, len(g), step):
                gc = g[c0 : c0 + step]
                ci, si = range_pairs(positions, gc, self.points, self.normals, near, d2max,
                                     self.cos_min)
                buf_c.append(ci)
                buf_s.append(si)
                n_buf += ci.size
                if n_buf >= self.ray_batch:
                    flush()
        flush()
        if not out_c:
            return empty, empty
        return np.concatenate(out_c), np.concatenate(out_s)
