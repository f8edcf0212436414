"""The tasks of a re-split (planner.mission.sortie_replan): the dropped vehicle's captures from
its drop on, grouped in unsplit time order into pieces of its unsplit trajectory
(``make_tasks``), and a task split between its captures into two (``_halves``)."""

from __future__ import annotations

from dataclasses import dataclass

from planner.io.planfile import Capture, VehiclePlan

_TASK_PAD_S = 1.0  # a task's piece starts / ends this long before / after its captures


@dataclass(frozen=True)
class SortieTask:
    """A piece of the dropped vehicle's unsplit trajectory: ``span_s`` (unsplit mission time)
    and its captures (unsplit times)."""

    index: int
    span_s: tuple[float, float]
    captures: tuple[Capture, ...]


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


__all__ = ["SortieTask", "make_tasks"]
