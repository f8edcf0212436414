"""Work stealing inside a planning round (issue 13 part 3: "balance the vehicles' work"; our
rule, the paper balances only through the allocation's d_delta term).

In a round the searches are interleaved: the vehicle whose plan ends earliest searches next
(planner.mission.outer_loop). Without stealing, a vehicle whose task sequence is used up waits for
the next
round while the others still work through theirs, and the round ends with it far behind: on a
small tall scene, where a round has few tasks and climbing costs time, one vehicle flew 387 s
and the others 68 and 104 s. With stealing (``SearchParams.work_stealing``; by default on tall
scenes only, planner.recon.tasks3d: on castle it cost 0.8 points of held-out coverage, 5 % more
photos
and 11 % more time), when the vehicle whose plan ends earliest has no task left (and is not
stuck or past the mission time budget), it takes the queued task nearest to its current end
position from another vehicle's queue, if that vehicle's plan ends later; the donor keeps the
order of the rest. Every search still pops one task, so a round still ends after as many
searches as it has tasks.

Stealing only behind a lag (``SearchParams.steal_lag_s``, on flat scenes with ``work_stealing``
None; ``steal_rule``): the thief takes a task only from a vehicle whose plan ends at least
the lag after its own, so vehicles that are level keep the allocation's sequences and only one
left far behind (a round with one task, allocated to the same vehicle round after round) takes
work.

Stealing only by the unallocated (``SearchParams.steal_unallocated``, flat scenes with
``work_stealing`` None): only a vehicle to which the round's allocation gave no task steals. A
round with fewer tasks than vehicles (a small scene: one task per round) then goes to the
vehicle whose plan ends earliest; a round in which every vehicle has tasks keeps the
allocation's sequences.

Hand-over (``hand_over``, on every scene; our rule). A task whose search gives its vehicle
nothing (no path, or no prefix of it ends where the vehicle can hover safely while the others
fly their plans, planner.mission.legs) is offered in the same round to the nearest other vehicle
that has not tried it and is not stuck itself. Without it, the allocation (which does not know
that the vehicle cannot serve the task) gave the same task to the same vehicle again in the
next round, the same search failed the same way, and the planning stopped on "no progress"
while another vehicle could still have served the task (tests/test_plan_gain_gsd.py: a small
scene stopped at 91.6 % of its 92 % target).
"""

from __future__ import annotations

from collections.abc import Collection, Mapping, Sequence

import numpy as np
from numpy.typing import ArrayLike

from planner.params import SearchParams


def steal_rule(sp: SearchParams, tall: bool) -> tuple[float, bool] | None:
    """How a round steals: (``steal_task``'s ``min_lag_s``, only vehicles the round's allocation
    gave no task), or None: no stealing. work_stealing False: None; True or a tall scene: (0,
    False); None on a flat scene: ``steal_unallocated`` and ``steal_lag_s`` (both unset: None).
    """
    if sp.work_stealing is False:
        return None
    if sp.work_stealing or tall:
        return 0.0, False
    if sp.steal_unallocated:
        return (sp.steal_lag_s or 0.0), True
    return None if sp.steal_lag_s is None else (sp.steal_lag_s, False)


def steal_task(queues: list[list[int]], t_end_s: Sequence[float], pos_enu: ArrayLike,
               tasks_xyz: ArrayLike, exclude: Collection[int] = (),
               min_lag_s: float = 0.0,
               tried: Mapping[int, Collection[int]] | None = None) -> int | None:
    """Move one queued task to the earliest idle vehicle, in place (see the module docstring).

    queues: per vehicle its remaining task indices; t_end_s: (n,) each vehicle's plan end;
    pos_enu: (n, 3) each vehicle's end position; tasks_xyz: (k, 3); exclude: vehicles that may
    not steal; min_lag_s: only from a vehicle whose plan ends more than this after the thief's;
    tried: task -> vehicles whose search for it appended nothing this round (a thief does not
    take back a task it failed and handed over: it would fail it again, round after round of
    searches until the work budget). Returns the vehicle that took a task, or None."""
    n = len(queues)
    free = [j for j in range(n) if not queues[j] and j not in exclude]
    busy = [j for j in range(n) if queues[j]]
    if not free or not busy:
        return None
    thief = min(free, key=lambda j: t_end_s[j])
    if t_end_s[thief] >= min(t_end_s[j] for j in busy):
        return None  # a vehicle with work left is earlier: it goes first anyway
    failed = tried or {}
    offers = [(j, t) for j in busy if t_end_s[j] > t_end_s[thief] + min_lag_s
              for t in queues[j] if thief not in failed.get(t, ())]
    if not offers:
        return None  # every vehicle with work left is within the lag, or only tried tasks
    pos = np.asarray(pos_enu, dtype=np.float64)[thief]
    tasks = np.asarray(tasks_xyz, dtype=np.float64)
    _, donor, task = min((float(np.linalg.norm(tasks[t] - pos)), j, t) for j, t in offers)
    queues[donor].remove(task)
    queues[thief].append(task)
    return thief


def hand_over(queues: list[list[int]], task: int, pos_enu: ArrayLike, tasks_xyz: ArrayLike,
              exclude: Collection[int] = ()) -> int | None:
    """Put ``task`` (whose search failed) first in the queue of the vehicle nearest to it, in
    place (see the module docstring). pos_enu: (n, 3) each vehicle's end position; tasks_xyz:
    (k, 3); exclude: vehicles that may not take it (the one that failed, those that tried it or
    are stuck or past the mission time budget). Returns the vehicle that took it, or None."""
    pos = np.asarray(pos_enu, dtype=np.float64)
    if pos.shape != (len(queues), 3):
        raise ValueError(f"hand_over: pos_enu must be ({len(queues)}, 3), got {pos.shape}")
    free = [j for j in range(len(queues)) if j not in exclude]
    if not free:
        return None
    target = np.asarray(tasks_xyz, dtype=np.float64)[task]
    taker = min(free, key=lambda j: (float(np.linalg.norm(pos[j] - target)), j))
    if task in queues[taker]:
        queues[taker].remove(task)
    queues[taker].insert(0, task)
    return taker
