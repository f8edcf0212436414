"""The flights of a re-split (planner.mission.sortie_replan): one remaining sortie while it is
re-split (``_Slot``) and a vehicle's sortie with the tasks it takes (``_Resplit.flight``: its own
part, the hover at its start point, C2 legs to and between the tasks' pieces and back, one yaw
quintic per leg), checked with the ``SortieContext``'s checker, and the shortest wait that makes
a placement safe within the battery (``_Resplit.place``)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.arrays import FloatArray
from planner.energy import trajectory_energy_wh
from planner.io.planfile import Capture, Plan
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
from planner.mission.sortie_tasks import SortieTask
from planner.search.kernels import Keepout
from planner.traj.trajectory import PiecewiseQuintic

_WAIT_STEP_S = 10.0  # hover at the start point longer when a placement is not separated
_MAX_WAITS = 6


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
        self.columns = {vid: Keepout.launch_column(self.launch[vid], self.start[vid])
                        for vid in self.rest}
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
