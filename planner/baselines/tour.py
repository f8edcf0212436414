"""The TSP baseline's visiting order: a nearest-neighbour open tour improved by 2-opt.

``open_tour`` is the order ``planner.baselines.tsp.tsp_plan`` flies its views in (moved here
from paper.py unchanged, so that module stays within its size).
"""

from __future__ import annotations

import numpy as np

from planner.arrays import FloatArray

#: 2-opt passes at most (a work budget, not a time one: the same tour at any machine load; each
#: pass tries every start i once, and the passes end earlier when one improves nothing)
TWO_OPT_MAX_PASSES = 400


def open_tour(pts: FloatArray, start: FloatArray,
              max_passes: int = TWO_OPT_MAX_PASSES) -> list[int]:
    """Nearest-neighbour tour from ``start`` improved by 2-opt (open path), bounded in passes."""
    n = len(pts)
    if n <= 2:
        return list(range(n))
    left = set(range(n))
    cur = int(np.argmin(np.linalg.norm(pts - start, axis=1)))
    order = [cur]
    left.remove(cur)
    while left:
        rest = np.fromiter(left, dtype=np.int64)
        nxt = int(rest[np.argmin(np.linalg.norm(pts[rest] - pts[cur], axis=1))])
        order.append(nxt)
        left.remove(nxt)
        cur = nxt
    o = np.array(order)
    improved, passes = True, 0
    while improved and passes < max_passes:
        improved, passes = False, passes + 1
        for i in range(1, n - 1):
            a, b = pts[o[i - 1]], pts[o[i]]
            cs = pts[o[i + 1:]]  # candidate ends j = i+1 .. n-1 of the reversed run o[i..j]
            ds = pts[o[i + 2:]]  # their successors (none for j = n-1: open path)
            cd = np.append(np.linalg.norm(cs[:-1] - ds, axis=1), 0.0)
            bd = np.append(np.linalg.norm(b - ds, axis=1), 0.0)
            gain = np.linalg.norm(a - b) + cd - np.linalg.norm(a - cs, axis=1) - bd
            j = int(np.argmax(gain))
            if gain[j] > 1e-6:
                jj = i + 1 + j
                o[i:jj + 1] = o[i:jj + 1][::-1].copy()
                improved = True
    return [int(x) for x in o]


__all__ = ["TWO_OPT_MAX_PASSES", "open_tour"]
