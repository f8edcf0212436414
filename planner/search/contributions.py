"""The contributions c of the candidate viewpoints for the hybrid-A* search
(planner.search.hybrid_astar; eq. 15, or the marginal gain with ``search_by_gain``).

``ContributionCache`` asks the ReconState for a candidate's contribution per camera direction
once and keeps it with the samples the candidate sees, so that a commit drops only the entries it
can change (``invalidate``: exact); ``best_direction`` is the best direction the vehicle can yaw
to since the previous capture at ``yaw_rate_fraction`` of its yaw-rate limit. With
``SearchParams.gain_stride`` > 1 the marginal gain is estimated on every gain_stride-th point
(planner.recon.strided_query).
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import FloatArray, IntArray
from planner.params import PlannerParams
from planner.recon import ReconState, strided_gain_query
from planner.search.search_types import ContributionSource

#: the most previous yaws whose yaw changes ``ContributionCache.best_direction`` remembers
YAW_MEMO_SIZE = 4096


class ContributionCache:
    """Contributions per candidate. candidates: (m, 3) metres ENU; recon: the ReconState;
    dir_yaw_rad: (k,) the yaw of the camera's discrete direction set (order of recon.query)."""

    def __init__(self, candidates: FloatArray, recon: ContributionSource,
                 dir_yaw_rad: FloatArray, params: PlannerParams) -> None:
        self.cands = candidates
        self.recon = recon
        self.dir_yaw = dir_yaw_rad
        self.params = params
        self.sp = params.search
        # contributions per candidate, with the samples the candidate sees: a commit changes
        # the c of a candidate only if it touched one of them (``invalidate``)
        self._c_cache: dict[int, tuple[FloatArray, IntArray | None]] = {}
        self._views_seen = int(getattr(recon, "n_views", 0))
        self.n_queries = 0
        # best_direction's yaw changes per previous yaw (a function of dir_yaw alone)
        self._yaw_memo: dict[float, tuple[FloatArray, float]] = {}

    def invalidate(self) -> None:
        """Forget the cached contributions the views committed since the last call changed
        (call after committing viewpoints to the ReconState): those of candidates that see a
        sample one of the new views sees. Exact: every other candidate's c is unchanged. A
        source without ``n_views`` / ``view_points`` / ``visibility`` forgets everything."""
        rs = self.recon
        n = getattr(rs, "n_views", None)
        if n is None or not hasattr(rs, "view_points") or n < self._views_seen:
            self._c_cache.clear()
            self._views_seen = 0 if n is None else int(n)
            return
        if n == self._views_seen:
            return
        new = [rs.view_points(v) for v in range(self._views_seen, n)]
        self._views_seen = int(n)
        if not any(len(p) for p in new):
            return
        touched = np.zeros(int(rs.n_points), dtype=np.bool_)  # type: ignore[attr-defined]
        for pts in new:
            touched[pts] = True
        stale = [k for k, (_, idx) in self._c_cache.items()
                 if idx is None or bool(touched[idx].any())]
        for k in stale:
            del self._c_cache[k]

    def contributions(self, cand: int) -> FloatArray:
        hit = self._c_cache.get(cand)
        if hit is not None:
            return hit[0]
        c, idx = self.compute(cand)
        self._c_cache[cand] = (c, idx)
        self.n_queries += 1
        return c

    def compute(self, cand: int) -> tuple[FloatArray, IntArray | None]:
        """The contributions of candidate ``cand`` (k,) and the sample indices it sees (None:
        the source has no ``visibility``), from the ReconState, without the cache: it reads
        the state and the visibility only (``planner.search.gain_ahead`` calls it in a thread
        while the state is held fixed)."""
        cap = self.sp.capture_gain_cap_h if self.sp.search_by_gain else None
        if cap is None:
            q = self.recon.query(self.cands[cand])
        elif self.sp.gain_stride > 1 and isinstance(self.recon, ReconState):
            q = strided_gain_query(self.recon, self.cands[cand], cap, self.sp.gain_stride)
        else:
            q = self.recon.query(self.cands[cand], cap)
        c = np.asarray(q[0], dtype=np.float64)
        vis = getattr(self.recon, "visibility", None)
        idx = None if vis is None else vis.view_set(self.cands[cand]).indices
        return c, idx

    def uncached(self, cands: IntArray) -> list[int]:
        """The candidates of ``cands`` (in order, each once) whose contribution is not cached."""
        return list(dict.fromkeys(int(c) for c in cands if int(c) not in self._c_cache))

    def prefetch_positions(self, cands: list[int]) -> None:
        """Ray-cast the visibility of these candidates in one batch (as ``prefetch``, whether
        their contribution is cached or not)."""
        vis = getattr(self.recon, "visibility", None)
        if len(cands) > 1 and vis is not None and hasattr(vis, "prefetch"):
            vis.prefetch(self.cands[cands])

    def store(self, results: list[tuple[int, FloatArray, IntArray | None]]) -> None:
        """Cache what ``compute`` returned (the values ``contributions`` computes; an
        entry cached meanwhile is kept)."""
        for cand, c, idx in results:
            if cand not in self._c_cache:
                self._c_cache[cand] = (c, idx)
                self.n_queries += 1

    def prefetch(self, cands: IntArray) -> None:
        """Ray-cast the visibility of the candidates whose contribution is not cached in one
        batch (planner.recon.visibility.Visibility.prefetch) before they are queried one by
        one: the same sets, less overhead per position."""
        vis = getattr(self.recon, "visibility", None)
        if vis is None or not hasattr(vis, "prefetch"):
            return
        todo = [int(c) for c in cands if int(c) not in self._c_cache]
        if len(todo) > 1:
            vis.prefetch(self.cands[todo])

    def _yaw_steps(self, prev_yaw: float) -> tuple[FloatArray, float]:
        """(k,) |yaw change| (rad, wrapped to [0, pi]) from prev_yaw to each direction's yaw,
        and its minimum: remembered per prev_yaw (a search's nodes carry the set's own yaws, so
        a few dozen values serve every call; at most ``YAW_MEMO_SIZE`` kept)."""
        hit = self._yaw_memo.get(prev_yaw)
        if hit is None:
            dyaw = np.abs((self.dir_yaw - prev_yaw + math.pi) % (2 * math.pi) - math.pi)
            if len(self._yaw_memo) >= YAW_MEMO_SIZE:
                self._yaw_memo.clear()
            hit = self._yaw_memo[prev_yaw] = (dyaw, float(dyaw.min()))
        return hit

    def best_direction(self, cand: int, prev_yaw: float | None, T_s: float) -> tuple[int, float]:
        c = self.contributions(cand)
        if prev_yaw is None:
            i = int(np.argmax(c))
            return i, float(c[i])
        dyaw, dyaw_min = self._yaw_steps(prev_yaw)
        reach = math.radians(self.params.limits.yaw_rate_dps) * T_s * self.sp.yaw_rate_fraction
        ok = dyaw <= max(reach, dyaw_min + 1e-9)
        i = int(np.argmax(np.where(ok, c, -np.inf)))
        return i, float(c[i])
