"""Lazy greedy selection (Minoux's accelerated greedy), the loop of the re-aiming pass
(planner.mission.reaim_captures).

The greedy takes, again and again, the candidate of the largest gain on the current state
(ties: the lowest index) until the best gain is no more than ``min_gain`` or the caller says
stop. The lazy form keeps every candidate in a priority queue under the gain it had when last
scored and re-scores only the one at the top: when gains never rise as the state grows (a
submodular objective), a re-scored gain that still tops every other queued value is the
largest of all, so the picks are the plain greedy's, pick for pick (tested with hypothesis
against ``plain_greedy``, its reference twin). The re-aiming's capture gain is not exactly
submodular (a second view of a point forms a pair, eq. 1-4, so a view can gain more once
another is taken); there the lazy form is the heuristic the pass uses, as the pruning pass
(planner.mission.prune_captures) does.

A blocked candidate (``blocked(k)`` True, e.g. too close in time to a photo taken) is dropped
for good: blocking only grows with the state.
"""

from __future__ import annotations

import heapq
from collections.abc import Callable, Sequence


def lazy_greedy(first_gains: Sequence[float], gain: Callable[[int], float],
                take: Callable[[int], bool], blocked: Callable[[int], bool],
                min_gain: float) -> list[int]:
    """The candidates taken, in order. first_gains[k]: k's gain on the start state; gain(k):
    its gain now; take(k): commit k, True to stop; blocked(k): k can no longer be taken."""
    heap = [(-float(g), k) for k, g in enumerate(first_gains)]
    heapq.heapify(heap)
    out: list[int] = []
    while heap:
        _, k = heapq.heappop(heap)
        if blocked(k):
            continue
        entry = (-float(gain(k)), k)
        if heap and entry > heap[0]:
            heapq.heappush(heap, entry)  # no longer the best: back in the queue
            continue
        if -entry[0] <= min_gain:
            break
        out.append(k)
        if take(k):
            break
    return out


def plain_greedy(n: int, gain: Callable[[int], float], take: Callable[[int], bool],
                 blocked: Callable[[int], bool], min_gain: float) -> list[int]:
    """The reference: every candidate re-scored at every step (as ``lazy_greedy``)."""
    out: list[int] = []
    left = set(range(n))
    while True:
        left = {k for k in left if not blocked(k)}
        if not left:
            return out
        best = max(sorted(left), key=lambda k: gain(k))  # max keeps the first of equals
        if gain(best) <= min_gain:
            return out
        out.append(best)
        left.discard(best)
        if take(best):
            return out


__all__ = ["lazy_greedy", "plain_greedy"]
