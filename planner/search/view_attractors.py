"""View attractors: neighbours offered at the views a global selection would pick
(``SearchParams.view_attractor_k``; not in the paper; issue 13 part 2, docs/benchmarks.md
"Photos at matched coverage VI").

The TSP baseline chooses its photos from every candidate by the greedy set-cover selection on
the additive heuristic (planner.recon.greedy_views); the search takes its photos only where it
flies, from the neighbours around v_ext. With this on, the same greedy selection is run once per
planning run on a copy of the fresh ReconState (the planner's own samples, never the held-out
ones; the copy: the planner's state is untouched), over the usable candidates, to the plan's
``recon.target_fraction``; every expansion is then also offered the ``view_attractor_k``
selected candidates nearest v_ext (Euclidean, within ``view_attractor_radius_factor`` x r_neib)
that no committed view has visited yet (a committed photo within half a lattice spacing: a
refit moves a capture off its lattice point), like the roof views' extra neighbours
(planner.search.roof_views). The score decides, as for any neighbour (with
``view_attractor_bonus`` > 0 such a neighbour's c counts that much more in W2 and W3); the
direction is the search's own choice at the candidate (the selected view's aim is the best of
the set there on a fresh state, and the search's c picks it when it still gains most).

Visited views are read off the ReconState the search holds at each call (its committed views
since the last call; all of them again after a rollback), so a re-plan's state is followed too.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from scipy.spatial import cKDTree

from planner.arrays import FloatArray, IntArray


class CommittedViews(Protocol):
    """What the attractors read of planner.recon.reconstructability.ReconState."""

    @property
    def n_views(self) -> int: ...

    def view(self, view_id: int) -> tuple[FloatArray, float, float]: ...


class ViewAttractors:
    """The selected views' candidates and the extra neighbours at them.

    cands: (m, 3) the search's candidate viewpoints, metres ENU; selected: candidate indices
    (rows of cands) of the selected views, in the selection's order (duplicates dropped);
    k: extra neighbours offered; r_neib_m: their radius around v_ext; visit_radius_m: a committed
    view this near a selected candidate visits it."""

    def __init__(self, cands: FloatArray, selected: IntArray, k: int, r_neib_m: float,
                 visit_radius_m: float) -> None:
        cands = np.asarray(cands, dtype=np.float64)
        if cands.ndim != 2 or cands.shape[1] != 3:
            raise ValueError(f"view attractors: candidates must be (m, 3), got {cands.shape}")
        sel = np.asarray(selected, dtype=np.int64).reshape(-1)
        if len(sel) and (sel.min() < 0 or sel.max() >= len(cands)):
            raise ValueError(f"view attractors: selected indices outside 0..{len(cands) - 1}")
        self.cand = np.array(list(dict.fromkeys(sel.tolist())), dtype=np.int64)
        self.pos = cands[self.cand] if len(self.cand) else np.zeros((0, 3))
        self.k = int(k)
        self.r_neib = float(r_neib_m)
        self.visit_r = float(visit_radius_m)
        self.tree = cKDTree(self.pos) if len(self.pos) else None
        self._row = {int(c): j for j, c in enumerate(self.cand)}
        self.visited = np.zeros(len(self.cand), dtype=bool)
        self._n_views = 0  # the recon's committed views already read
        self._recon_id = -1

    def _follow(self, recon: CommittedViews) -> None:
        """Mark the selected candidates visited by recon's views committed since the last call
        (from scratch when the recon is another one or was rolled back)."""
        n = int(recon.n_views)
        if id(recon) != self._recon_id or n < self._n_views:
            self.visited[:] = False
            self._n_views = 0
            self._recon_id = id(recon)
        if self.tree is None or n == self._n_views:
            self._n_views = n
            return
        pts = np.array([recon.view(j)[0] for j in range(self._n_views, n)])
        for hits in self.tree.query_ball_point(pts, r=self.visit_r):
            self.visited[hits] = True
        self._n_views = n

    @classmethod
    def select(cls, cands: FloatArray, usable: np.ndarray, recon: Any, target: float, seed: int,
               k: int, r_neib_m: float, visit_radius_m: float) -> ViewAttractors:
        """The attractors of the greedy selection (planner.recon.greedy_views, the TSP
        baseline's) over the usable candidates (usable: (m,) bool over cands) to ``target``,
        run on a copy of recon (a ReconState; left as it was)."""
        from planner.recon.greedy_views import greedy_views

        rows = np.flatnonzero(np.asarray(usable, dtype=bool))
        views, _ = greedy_views(recon.copy(), np.asarray(cands, np.float64)[rows], target, seed)
        sel = rows[np.array([i for i, _ in views], dtype=np.int64)]
        return cls(cands, sel, k, r_neib_m, visit_radius_m)

    def is_open(self, cand: int) -> bool:
        """Whether candidate ``cand`` is a selected view not visited (as of the last call)."""
        j = self._row.get(int(cand))
        return j is not None and not bool(self.visited[j])

    @property
    def n_open(self) -> int:
        """Selected views not visited yet (as of the last call)."""
        return int(np.count_nonzero(~self.visited))

    def extra(self, v_ext: FloatArray, usable: np.ndarray, closed: set[int], current: int,
              recon: CommittedViews) -> IntArray:
        """The at most k selected candidates nearest v_ext within r_neib that are usable, not
        closed, not ``current`` and not visited by recon's committed views."""
        self._follow(recon)
        if self.tree is None:
            return np.zeros(0, dtype=np.int64)
        c = np.asarray(v_ext, dtype=np.float64)
        jj = np.sort(np.asarray(self.tree.query_ball_point(c, r=self.r_neib), dtype=np.int64))
        jj = jj[~self.visited[jj]]
        if len(jj) == 0:
            return np.zeros(0, dtype=np.int64)
        d2 = ((self.pos[jj] - c) ** 2).sum(axis=1)
        out: list[int] = []
        for j in jj[np.argsort(d2, kind="stable")]:
            cj = int(self.cand[j])
            if usable[cj] and cj not in closed and cj != current:
                out.append(cj)
                if len(out) == self.k:
                    break
        return np.array(out, dtype=np.int64)


__all__ = ["ViewAttractors"]
