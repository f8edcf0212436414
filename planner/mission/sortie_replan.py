"""Re-splitting the remaining sorties after a vehicle dropped out (issue 14, parts 1 and 2).

``replan_sorties(plan, dropped, next_sortie, from_s, ctx, keepouts)`` is pure and synchronous
(the fleet calls it in SWAP, every vehicle on the ground: no splice). ``plan`` has sorties
(planner.mission.sorties); vehicle ``dropped`` left during sortie ``next_sortie`` (1-based: the
first sortie not flown yet is ``next_sortie + 1``); ``from_s`` is the unsplit mission time
(``plan.vehicles``' trajectories) from which its work was not flown.

- **Tasks**: the dropped vehicle's captures from ``from_s`` on, grouped in unsplit time order
  into pieces of its unsplit trajectory at most ``BatteryParams.replan_task_s`` long
  (planner.mission.sortie_tasks; from ``_TASK_PAD_S`` before the first capture to
  ``_TASK_PAD_S`` after the last; neighbouring tasks meet halfway between their captures). A
  task is flown as that piece of the trajectory, so it takes its captures from the poses the
  planner chose.
- **Placement** (greedy, tasks in unsplit order; the flights: planner.mission.sortie_placement):
  a task goes to the remaining vehicle and remaining sortie where it adds the least sortie time:
  after that vehicle's own part of the sortie (which ends at rest at its start point), the
  vehicle hovers there (``wait``, in its own launch column), flies a leg to the task's state
  (position, velocity, acceleration: C2, the sortie legs' three routes of
  planner.mission.sortie_legs), the task's piece, legs to its next tasks in that sortie, and a
  leg back to rest at its start point. Yaw follows one quintic per leg matching yaw, rate and
  acceleration at both ends. Every leg and piece is checked with the ``SortieContext``'s checker
  against the other vehicles of that sortie (their own parts and their tasks) and the keep-outs
  (the others' launch columns, ``keepouts``: the dropped vehicle's column). A placement is kept
  only when the vehicle's sortie (climb and landing included) fits ``BatteryParams.usable_wh``;
  when no remaining sortie takes the task, a new sortie is appended (``added_sorties``). A task
  no fresh battery can fly, or with no safe placement, is split between its captures into two
  (``split``), and a single capture's that still has none is ``unreachable`` (its captures are
  reported, never silently lost).
- The flown sorties are unchanged; the re-planned ones (``next_sortie + 1``, ...) leave out the
  dropped vehicle and record the re-plan (``Sortie.replan``: the dropped vehicle and the tasks
  each vehicle took, in unsplit time). Figures (``SortieReplan.summary()``): added sorties and
  mission time (sortie durations, climbs and landings, swaps ``BatteryParams.swap_s``), the
  captures re-allocated and unreachable, and the share of the remaining captures now reachable.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

from planner.errors import PlanningError
from planner.io.planfile import Capture, Plan, VehiclePlan
from planner.io.sortie_file import Sortie
from planner.mission.sortie_legs import SortieContext, _Build
from planner.mission.sortie_placement import _Resplit, _Slot
from planner.mission.sortie_tasks import SortieTask, _halves, make_tasks
from planner.search.kernels import Keepout

log = logging.getLogger(__name__)

@dataclass
class SortieReplan:
    """The re-split plan and what it costs (see the module docstring)."""

    plan: Plan
    dropped: str
    first_sortie: int  # 1-based: the first re-planned sortie
    tasks: list[SortieTask]
    assigned: dict[int, tuple[str, int]]  # task index -> (vehicle, 1-based sortie)
    unreachable: list[int]
    split: list[int]  # tasks too long for one battery, re-made as two (later in ``tasks``)
    added_sorties: int
    added_time_s: float
    captures_remaining: int  # every vehicle's captures of the re-planned sorties, before
    metrics: dict[str, Any] = field(default_factory=dict)

    @property
    def captures_reallocated(self) -> int:
        return sum(len(self.tasks[i].captures) for i in self.assigned)

    @property
    def captures_unreachable(self) -> int:
        return sum(len(self.tasks[i].captures) for i in self.unreachable)

    @property
    def coverage_reachable(self) -> float:
        """Share of the remaining sorties' captures (the dropped vehicle's included) that the
        re-split flies."""
        n = self.captures_remaining
        return 1.0 if n == 0 else (n - self.captures_unreachable) / n

    def summary(self) -> dict[str, Any]:
        return {"dropped": self.dropped, "first_sortie": self.first_sortie,
                "sorties": len(self.plan.sorties or []), "added_sorties": self.added_sorties,
                "added_time_s": round(self.added_time_s, 1), "tasks": len(self.tasks),
                "captures_reallocated": self.captures_reallocated,
                "captures_unreachable": self.captures_unreachable,
                "coverage_reachable": round(self.coverage_reachable, 4),
                "assigned": {str(i): [vid, k] for i, (vid, k) in sorted(self.assigned.items())}}


def replan_sorties(plan: Plan, dropped: str, next_sortie: int, from_s: float,
                   ctx: SortieContext, keepouts: Sequence[Keepout] = ()) -> SortieReplan:
    """The plan with its sorties after ``next_sortie`` (1-based, the last one flown or being
    flown) re-split without vehicle ``dropped`` (see the module docstring). Raises
    PlanningError on a plan without sorties, an unknown vehicle or a sortie index outside it."""
    sorties = plan.sorties or []
    if not sorties:
        raise PlanningError("the plan has no sorties to re-split")
    if dropped not in {v.id for v in plan.vehicles}:
        raise PlanningError(f"{dropped!r} is not a vehicle of the plan")
    if not 1 <= next_sortie <= len(sorties):
        raise PlanningError(f"sortie {next_sortie} is not one of the plan's {len(sorties)}")
    if len(plan.vehicles) < 2:
        raise PlanningError("no vehicle left to take the dropped vehicle's tasks",
                            vehicle_id=dropped)
    r = _Resplit(plan, dropped, ctx, keepouts)
    bp = r.bp
    tasks = make_tasks(r.dv, from_s, bp.replan_task_s)
    old = sorties[next_sortie:]
    slots: list[_Slot] = []
    for s in old:
        own = {vid: None for vid in r.rest} | {v.id: v.trajectory for v in s.vehicles
                                               if v.id in r.rest}
        own_caps: dict[str, list[Capture]] = {vid: [] for vid in r.rest} | {
            v.id: list(v.captures) for v in s.vehicles if v.id in r.rest}
        slot = _Slot(s.index, s.plan_span_s, s.wait_s, own, own_caps,
                     {vid: [] for vid in r.rest}, {}, {})
        for vid in r.rest:
            base = r.flight(slot, vid, [], 0.0)
            assert base is not None
            if base[0].T:
                slot.built[vid] = base
        slots.append(slot)
    assigned: dict[int, tuple[str, int]] = {}
    unreachable: list[int] = []
    first = list(tasks)
    split: list[int] = []
    queue = list(tasks)
    while queue:
        task = queue.pop(0)
        best: tuple[float, _Slot, str, float, tuple[_Build, list[Capture]]] | None = None
        for slot in slots:
            before = slot.duration_s()
            for vid in r.rest:
                if vid in slot.built and r.energy_wh(vid, slot.built[vid][0]) + r.piece_wh(
                        task) > r.bp.usable_wh:
                    continue  # its sortie has no room for the piece alone
                placed = r.place(slot, vid, [tasks[i] for i in slot.tasks[vid]] + [task])
                if placed is None:
                    continue
                trial = dict(slot.built)
                trial[vid] = placed[1]
                cost = max(b.t_end for b, _ in trial.values()) - before
                if slot.new:
                    cost -= 1e-3  # an appended sortie already costs its swap: fill it first
                if best is None or cost < best[0] - 1e-9:
                    best = (cost, slot, vid, placed[0], placed[1])
        if best is None:  # a new sortie for it
            slot = _Slot(len(sorties[:next_sortie]) + len(slots) + 1, task.span_s, 0.0,
                         {vid: None for vid in r.rest}, {vid: [] for vid in r.rest},
                         {vid: [] for vid in r.rest}, {}, {}, new=True)
            for vid in r.rest:
                placed = r.place(slot, vid, [task])
                if placed is not None and (best is None or placed[1][0].t_end < best[0]):
                    best = (placed[1][0].t_end, slot, vid, placed[0], placed[1])
            if best is None and len(task.captures) > 1:  # too long for one battery: halves
                halves = _halves(task, len(tasks))
                split.append(task.index)
                tasks.extend(halves)
                queue[:0] = halves
                continue
            if best is None:
                log.info("task %d (%.0f-%.0f s, %d captures) of %s: no sortie can fly it",
                         task.index, *task.span_s, len(task.captures), dropped)
                unreachable.append(task.index)
                continue
            slots.append(slot)
        _, slot, vid, w, built = best
        slot.tasks[vid].append(task.index)
        slot.wait[vid] = w
        slot.built[vid] = built
        assigned[task.index] = (vid, slot.index)
        if slot.new:
            lo = min(slot.span_s[0], task.span_s[0])
            slot.span_s = (lo, max(slot.span_s[1], task.span_s[1]))
    new_sorties = []
    for k, slot in enumerate(slots, start=next_sortie + 1):
        vps, wh = [], {}
        for vid in r.rest:
            if vid not in slot.built:
                continue
            b, vcaps = slot.built[vid]
            vps.append(VehiclePlan(vid, r.launch[vid].copy(), b.trajectory(),
                                   sorted(vcaps, key=lambda c: c.t_s)))
            wh[vid] = r.energy_wh(vid, b)
        if not vps:
            continue
        rec = {"dropped": dropped, "after_sortie": next_sortie, "appended": slot.new,
               "tasks": {vid: [list(tasks[i].span_s) for i in slot.tasks[vid]]
                         for vid in r.rest if slot.tasks[vid]}}
        new_sorties.append(Sortie(k, slot.span_s, vps, wh, slot.wait_s, replan=rec))
    for k, s in enumerate(new_sorties, start=next_sortie + 1):
        s.index = k
    out_sorties = list(sorties[:next_sortie]) + new_sorties
    h = max(float(r.start[v][2] - r.launch[v][2]) for v in r.rest)
    per_sortie_s = h / bp.takeoff_mps + h / bp.land_mps + bp.swap_s
    old_s = sum(s.duration_s for s in old) + len(old) * per_sortie_s
    new_s = sum(s.duration_s for s in new_sorties) + len(new_sorties) * per_sortie_s
    metrics = dict(plan.metrics)
    res = SortieReplan(replace(plan, sorties=out_sorties, metrics=metrics), dropped,
                       next_sortie + 1, tasks, assigned, unreachable,
                       split, len(new_sorties) - len(old), new_s - old_s,
                       sum(len(v.captures) for s in old for v in s.vehicles)
                       + sum(len(t.captures) for t in first
                             if t.span_s[0] < (old[0].plan_span_s[0] if old else math.inf)))
    metrics["sortie_replans"] = [*plan.metrics.get("sortie_replans", []), res.summary()]
    log.info("re-split after %s: %d tasks, %d unreachable, %d sorties (%+d), %+.0f s", dropped,
             len(tasks), len(unreachable), len(out_sorties), res.added_sorties, res.added_time_s)
    return res


__all__ = ["SortieReplan", "replan_sorties"]
