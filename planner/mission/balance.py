"""Work stealing inside a planning round (issue 13 part 3: "balance the vehicles' work"; our
rule, the paper balances only through the allocation's d_delta term).

In a round the searches are interleaved: the vehicle whose plan ends earliest searches next
(planner.mission.outer_loop). Without stealing, a vehicle whose task sequence is used up waits for
the next
round while the others still work through theirs, and the round ends with it far behind: on a
small tall scene, where a round has few tasks and climbing costs time, one vehicle flew 387 s
and the others 68 and 104 s. With stealing (``SearchParams.work_stealing``; by default on tall
scenes only, planner.recon.tasks3d; its cost on castle below), when the vehicle whose plan
ends earliest has no task left (and is not stuck or past the mission time budget), it takes
the queued task nearest to its current end position from another vehicle's queue, if that
vehicle's plan ends later; the donor keeps the order of the rest. Every search still pops one
task, so a round still ends after as many searches as it has tasks.

Why stealing costs on castle (measured 2026-12-24, one plan each, load 15-20, the niced busy
loop beside it not running 68-81 % of the time): with ``work_stealing`` True 21.9 s CPU against
17.8 s, 892 photos against 870, 1273 s max mission time against 1149 s, 151 Wh against 139, 9.9
km against 9.2 (held-out h' >= 12 93.0 % against 91.3 %, own 93.7 %: it overshoots the target).
Castle's rounds give every vehicle several tasks and the vehicles are level (the balance slack
keeps them within about a minute), so whichever empties its queue first takes the task nearest
to it out of another's PSO-ordered sequence: a longer transit for the thief, a broken order for
the donor, more searches; it balances nothing that was unbalanced.

Stealing only behind a lag (``SearchParams.steal_lag_s``, on flat scenes with ``work_stealing``
None; ``steal_rule``): the thief takes a task only from a vehicle whose plan ends at least
the lag after its own. Measured, not the default: castle with 60 s 24.9 s CPU, 896 photos,
1178 s, 141 Wh (92.0 %); the small GSD scene of tests/test_plan_gain_gsd.py (772 / 86 s per
vehicle without stealing) 297 / 362 s with 60 s but 580 / 245 s with 30 s and 528 / 184 s with
120 s: one task per round makes the lag rule erratic.

Stealing only by the unallocated (``SearchParams.steal_unallocated``, flat scenes with
``work_stealing`` None): only a vehicle to which the round's allocation gave no task steals. A
round with fewer tasks than vehicles (the small scene: one task per round, which the PSO gave
to the same vehicle round after round) then goes to the vehicle whose plan ends earliest; a
round in which every vehicle has tasks keeps the allocation's sequences. Measured: the small
scene 271 / 266 s (as with ``work_stealing`` True; 2.6 s CPU against 4.5 s without stealing,
coverage target reached); castle the same plan as without it, every figure equal (its rounds
always give every vehicle a task), 20.2 s CPU against 17.8 s at a busier moment (busy loop not
running 81 % against 69 %). Off by default: the CPU criterion (<= 5 %) was not shown under that
load, and town and school were not planned with it.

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
