"""Global greedy view selection on the ADDITIVE heuristic (Smith et al. 2018's choice of views):
the TSP baseline's selection (planner.baselines.tsp) and the search's view attractors
(planner.search.view_attractors) run this one loop.

A view's gain is the sum over the points it sees of min(dh, h_goal - h)+ (h_goal: the h at
which h' reaches good_h) plus k7 per newly seen point (without it the first view has no pair
and no gain); stochastic greedy: each step evaluates ``sample`` random candidates (drawn with
``seed``) and commits the best (candidate, direction) to the ReconState, until its coverage
reaches ``target``, ``max_views`` views or no sampled candidate gains.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from planner.arrays import FloatArray

#: candidates evaluated per step of the stochastic greedy
GREEDY_SAMPLE = 80
#: a bound on planning time only: the greedy selection stops at the coverage target first on
#: every built-in scene (school needs about 1500 views for 92 %). At 900 it stopped school at
#: 56 %, which made the TSP baseline's mission time incomparable with a plan that reaches it.
GREEDY_MAX_VIEWS = 3000


def additive_gains(recon: Any, pos: FloatArray, h_goal: float) -> FloatArray:
    """Additive-heuristic gain of a view at pos for every direction (k,). Uses the ReconState's
    per-point terms (``ReconState.view_terms``) so that the increments are exactly eq. 5's."""
    vt = recon.view_terms(pos)
    room = np.maximum(h_goal - vt.h, 0.0)
    per = np.minimum(vt.delta_h, room) + recon.params.k7 * vt.is_new
    return np.asarray(vt.fov.astype(np.float64) @ per)


def greedy_views(recon: Any, cands: FloatArray, target: float, seed: int,
                 sample: int = GREEDY_SAMPLE, max_views: int = GREEDY_MAX_VIEWS
                 ) -> tuple[list[tuple[int, int]], list[float]]:
    """The greedy selection (see the module docstring) over cands (m, 3), metres ENU, committed
    to ``recon`` (a ReconState: pass a copy to keep yours). -> the views in order as
    (candidate row, direction index) and the recon's coverage after each."""
    rp = recon.params
    h_goal = 2.0 / rp.k3 * math.atanh(min(rp.good_h / rp.h_max, 0.999))
    rng = np.random.default_rng(seed)
    views: list[tuple[int, int]] = []
    cov_after: list[float] = []
    used: set[int] = set()
    while len(views) < max_views and recon.coverage_fraction() < target:
        pick = rng.choice(len(cands), size=min(sample, len(cands)), replace=False)
        best = (0.0, -1, -1)
        for i in pick:
            if int(i) in used:
                continue
            g = additive_gains(recon, cands[i], h_goal)
            k = int(np.argmax(g))
            if g[k] > best[0]:
                best = (float(g[k]), int(i), k)
        if best[1] < 0:
            break
        used.add(best[1])
        recon.commit_direction(cands[best[1]], best[2])
        views.append((best[1], best[2]))
        cov_after.append(recon.coverage_fraction())
    return views, cov_after


__all__ = ["GREEDY_MAX_VIEWS", "GREEDY_SAMPLE", "additive_gains", "greedy_views"]
