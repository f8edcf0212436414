"""Re-splitting the remaining sorties after a vehicle dropped out (issue 14, parts 1 and 2).

``replan_sorties(plan, dropped, next_sortie, from_s, ctx, keepouts)`` is pure and synchronous
(the fleet calls it in SWAP, every vehicle on the ground: no splice). ``plan`` has sorties
(planner.mission.sorties); vehicle ``dropped`` left during sortie ``next_sortie`` (1-based: the
first sortie not flown yet is ``next_sortie + 1``); ``from_s`` is the unsplit mission time
(``plan.vehicles``' trajectories) from which its work was not flown.

- **Tasks**: the dropped vehicle's captures from ``from_s`` on, grouped in unsplit time order
  into pieces of its unsplit trajectory at most ``BatteryParams.replan_task_s`` long (from
  ``_TASK_PAD_S`` before the first capture to ``_TASK_PAD_S`` after the last; neighbouring
  tasks meet halfway between their captures). A task is flown as that piece of the trajectory,
  so it takes its captures from the poses the planner chose.
- **Placement** (greedy, tasks in unsplit order): a task goes to the remaining vehicle and
  remaining sortie where it adds the least sortie time: after that vehicle's own part of the
  sortie (which ends at rest at its start point), the vehicle hovers there (``wait``, in its own
  launch column), flies a leg to the task's state (position, velocity, acceleration: C2, the
  sortie legs' three routes of planner.mission.sortie_legs), the task's piece, legs to its next
  tasks in that sortie, and a leg back to rest at its start point. Yaw follows one quintic per
  leg matching yaw, rate and acceleration at both ends. Every leg and piece is checked with the
  ``SortieContext``'s checker against the other vehicles of that sortie (their own parts and
  their tasks) and the keep-outs (the others' launch columns, ``keepouts``: the dropped
  vehicle's column). A placement is kept only when the vehicle's sortie (climb and landing
  included) fits ``BatteryParams.usable_wh``; when no remaining sortie takes the task, a new
  sortie is appended (``added_sorties``). A task no fresh battery can fly, or with no safe
  placement, is split between its captures into two (``split``), and a single capture's
  that still has none is ``unreachable`` (its captures are reported, never silently lost).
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

import numpy as np

from planner.arrays import FloatArray
from planner.energy import trajectory_energy_wh
from planner.errors import PlanningError
from planner.io.planfile import Capture, Plan, VehiclePlan
from planner.io.sortie_file import Sortie
from planner.mission.sortie_legs import (
    SortieContext,
    _Build,
    _check,
    _hover3,
    _options,
    ground_wh,
    shift_coeffs,
    slice_segments,
)
from planner.search.kernels import Keepout
from planner.traj.trajectory import PiecewiseQuintic

log = logging.getLogger(__name__)

_TASK_PAD_S = 1.0  # a task's piece starts / ends this long before / after its captures
_WAIT_STEP_S = 10.0  # hover at the start point longer when a placement is not separated
_MAX_WAITS = 6


@dataclass(frozen=True)
class SortieTask:
    """A piece of the dropped vehicle's unsplit trajectory: ``span_s`` (unsplit mission time)
    and its captures (unsplit times)."""

    index: int
    span_s: tuple[float, float]
    captures: tuple[Capture, ...]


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


def make_tasks(dv: VehiclePlan, from_s: float, task_s: float) -> list[SortieTask]:
    """The dropped vehicle ``dv``'s (unsplit plan) tasks from ``from_s`` on (module docstring)."""
    caps = sorted((c for c in dv.captures if c.t_s >= from_s - 1e-9), key=lambda c: c.t_s)
    groups: list[list[Capture]] = []
    for c in caps:
        if groups and c.t_s - groups[-1][0].t_s <= task_s:
            groups[-1].append(c)
        else:
            groups.append([c])
    end = float(dv.trajectory.duration_s)
    out = []
    for i, g in enumerate(groups):
        a = max(from_s, g[0].t_s - _TASK_PAD_S, 0.0)
        if i > 0:
            a = max(a, (groups[i - 1][-1].t_s + g[0].t_s) / 2)
        b = min(end, g[-1].t_s + _TASK_PAD_S)
        if i + 1 < len(groups):
            b = min(b, (g[-1].t_s + groups[i + 1][0].t_s) / 2)
        out.append(SortieTask(i, (float(a), float(b)), tuple(g)))
    return out


def _halves(task: SortieTask, n: int) -> list[SortieTask]:
    """``task`` split between its captures into two (indices n, n + 1)."""
    caps = task.captures
    k = len(caps) // 2
    mid = (caps[k - 1].t_s + caps[k].t_s) / 2
    return [SortieTask(n, (task.span_s[0], mid), caps[:k]),
            SortieTask(n + 1, (mid, task.span_s[1]), caps[k:])]


def _yaw_quintic(y0: tuple[float, float, float], y1: tuple[float, float, float], T: float
                 ) -> FloatArray:
    """Coefficients (6,) of a quintic from (yaw, rate, acc) y0 at 0 to y1 at T."""
    c0, c1, c2 = y0[0], y0[1], y0[2] / 2.0
    dp = y1[0] - c0 - c1 * T - c2 * T * T
    dv = y1[1] - c1 - y0[2] * T
    da = y1[2] - y0[2]
    c3 = (10 * dp - 4 * dv * T + 0.5 * da * T * T) / T**3
    c4 = (-15 * dp + 7 * dv * T - da * T * T) / T**4
    c5 = (6 * dp - 3 * dv * T + 0.5 * da * T * T) / T**5
    return np.array([c0, c1, c2, c3, c4, c5])


def _add_legs(b: _Build, legs: list[tuple[float, FloatArray]], y0: tuple[float, float, float],
              y1: tuple[float, float, float]) -> None:
    """Append xyz legs (T, coeffs (3, 6)) with one yaw quintic over all of them."""
    total = sum(T for T, _ in legs)
    if total <= 0.0:
        return
    cy = _yaw_quintic(y0, y1, total)
    s = 0.0
    for T, c3 in legs:
        c = np.zeros((4, 6))
        c[:3] = c3
        c[3] = shift_coeffs(cy, s)
        b.add(T, c)
        s += T


def _yaw_state(traj: PiecewiseQuintic, t: float) -> tuple[float, float, float]:
    return (float(traj.yaw(t)), float(traj.yaw(t, 1)), float(traj.yaw(t, 2)))


@dataclass
class _Slot:
    """One remaining sortie while it is re-split: per vehicle its own part (None: absent), its
    own captures (sortie time), the tasks it takes, the hover before them, the result."""

    index: int  # 1-based
    span_s: tuple[float, float]
    wait_s: float
    own: dict[str, PiecewiseQuintic | None]
    own_caps: dict[str, list[Capture]]
    tasks: dict[str, list[int]]
    wait: dict[str, float]
    built: dict[str, tuple[_Build, list[Capture]]]
    new: bool = False

    def duration_s(self) -> float:
        return max((b.t_end for b, _ in self.built.values()), default=0.0)


class _Resplit:
    def __init__(self, plan: Plan, dropped: str, ctx: SortieContext,
                 keepouts: Sequence[Keepout]) -> None:
        self.ctx = ctx
        self.bp = ctx.params.battery
        self.dv = plan.vehicle(dropped)
        self.rest = [v.id for v in plan.vehicles if v.id != dropped]
        self.start = {v.id: np.asarray(v.trajectory.position(0.0), dtype=np.float64)
                      for v in plan.vehicles}
        self.launch = {v.id: np.asarray(v.launch_enu, dtype=np.float64) for v in plan.vehicles}
        self.columns = {vid: Keepout(self.launch[vid][:2].copy(), float(self.launch[vid][2]) - 1.0,
                                     float(self.start[vid][2])) for vid in self.rest}
        self.keepouts = list(keepouts)
        self.ground = {vid: ground_wh(float(self.start[vid][2] - self.launch[vid][2]), self.bp,
                                      ctx.energy) for vid in self.rest}
        self._piece_wh: dict[int, float] = {}

    def energy_wh(self, vid: str, b: _Build) -> float:
        if not b.T:
            return 0.0
        return self.ground[vid] + trajectory_energy_wh(b.trajectory(), self.ctx.energy)

    def piece_wh(self, task: SortieTask) -> float:
        """Energy of the task's piece alone (a lower bound of what it adds to a sortie)."""
        if task.index not in self._piece_wh:
            b = _Build()
            for T, c in zip(*slice_segments(self.dv.trajectory, *task.span_s), strict=True):
                b.add(T, c)
            self._piece_wh[task.index] = trajectory_energy_wh(b.trajectory(), self.ctx.energy)
        return self._piece_wh[task.index]

    def flight(self, slot: _Slot, vid: str, tasks: list[SortieTask], wait_s: float
               ) -> tuple[_Build, list[Capture]] | None:
        """Vehicle vid's sortie: its own part, then (after ``wait_s``) ``tasks``, checked; None
        when a leg or piece has no safe route."""
        b = _Build()
        own = slot.own[vid]
        caps = list(slot.own_caps[vid])
        if own is not None:
            for T, c in zip(own.T_s, own.coeffs, strict=True):
                b.add(float(T), np.asarray(c))
        if not tasks:
            return b, caps
        others = [ob.timeline() for o, (ob, _) in slot.built.items() if o != vid]
        kos = [k for o, k in self.columns.items() if o != vid] + self.keepouts
        dt = self.dv.trajectory
        z = np.zeros(3)
        yaw = _yaw_state(own, float(own.duration_s)) if own is not None else (
            float(dt.yaw(tasks[0].span_s[0])), 0.0, 0.0)
        yaw = (yaw[0], 0.0, 0.0)
        home = self.start[vid]
        if wait_s > 0.0 or own is None:
            hover = [(max(wait_s, 0.0), _hover3(home))] if wait_s > 0.0 else []
            if hover and not _check(self.ctx, hover, b.t_end, others, kos):
                return None
            for T, c3 in hover:
                b.add_xyz(T, c3, yaw[0])
        p, v, a = home, z, z
        for task in tasks:
            u0, u1 = task.span_s
            st = dt.state_at(u0)
            y1 = _yaw_state(dt, u0)
            legs = next((lg for lg in _options(p, v, a, st.pos_enu, st.vel_enu, st.acc_enu,
                                               self.ctx, rising=True)
                         if _check(self.ctx, lg, b.t_end, others, kos)), None)
            if legs is None:
                return None
            _add_legs(b, legs, yaw, y1)
            Ts, cs = slice_segments(dt, u0, u1)
            piece = [(T, np.asarray(c)[:3]) for T, c in zip(Ts, cs, strict=True)]
            if not _check(self.ctx, piece, b.t_end, others, kos):
                return None
            t_in = b.t_end
            for T, c in zip(Ts, cs, strict=True):
                b.add(T, c)
            caps += [Capture(t_in + c.t_s - u0, np.asarray(c.pos_enu).copy(), c.yaw_rad,
                             c.gimbal_pitch_rad) for c in task.captures]
            end = dt.state_at(u1)
            p, v, a = end.pos_enu, end.vel_enu, end.acc_enu
            yaw = _yaw_state(dt, u1)
        back = next((lg for lg in _options(p, v, a, home, z, z, self.ctx, rising=False)
                     if _check(self.ctx, lg, b.t_end, others, kos)), None)
        if back is None:
            return None
        _add_legs(b, back, yaw, (yaw[0], 0.0, 0.0))
        return b, caps

    def place(self, slot: _Slot, vid: str, tasks: list[SortieTask]
              ) -> tuple[float, tuple[_Build, list[Capture]]] | None:
        """The shortest waiting placement of ``tasks`` as vid's in ``slot`` that is safe and fits
        the battery: (wait, built) or None."""
        usable = self.bp.usable_wh
        w0 = slot.wait.get(vid, 0.0)
        for k in range(_MAX_WAITS):
            w = w0 + k * _WAIT_STEP_S
            got = self.flight(slot, vid, tasks, w)
            if got is None:
                continue
            if self.energy_wh(vid, got[0]) > usable + 1e-9:
                return None  # waiting longer only costs more
            return w, got
        return None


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


__all__ = ["SortieReplan", "SortieTask", "make_tasks", "replan_sorties"]
