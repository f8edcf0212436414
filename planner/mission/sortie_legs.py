"""The pieces planner.mission.sorties builds sortie trajectories from: the growing trajectory
(``_Build``), slices of the unsplit one, the approach / return legs over their three routes
(direct, over the start point, via the safe altitude) checked with a ``SortieContext``, and the
energy of a trajectory and of the climb and descent at the launch point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.energy import EnergyParams, power_w
from planner.params import BatteryParams, PlannerParams
from planner.search.kernels import Keepout, Timeline, quintic_coeffs, stop_segments
from planner.traj.trajectory import PiecewiseQuintic, TrajectoryLimitError, min_jerk_through


def shift_coeffs(c: FloatArray, s: float) -> FloatArray:
    """Coefficients (..., 6) of p(s + u) in u, for p with coefficients c (Taylor shift)."""
    n = c.shape[-1]
    m = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            m[i, j] = math.comb(i, j) * s ** (i - j)
    return np.asarray(c @ m)


def slice_segments(traj: PiecewiseQuintic, t_a: float, t_b: float
                   ) -> tuple[list[float], list[FloatArray]]:
    """The part [t_a, t_b] of traj as (durations, coefficients (4, 6)) in order."""
    Ts: list[float] = []
    cs: list[FloatArray] = []
    for t0, T, c in zip(traj.t0_s, traj.T_s, traj.coeffs, strict=True):
        u0, u1 = max(t_a - float(t0), 0.0), min(t_b - float(t0), float(T))
        if u1 - u0 > 1e-6:
            Ts.append(u1 - u0)
            cs.append(shift_coeffs(np.asarray(c), u0))
    return Ts, cs


@dataclass
class _Build:
    """One vehicle's sortie trajectory while it grows (time from 0)."""

    T: list[float] = field(default_factory=list)
    C: list[FloatArray] = field(default_factory=list)

    @property
    def t_end(self) -> float:
        return float(sum(self.T))

    def add(self, T: float, c: FloatArray) -> None:
        self.T.append(float(T))
        self.C.append(np.asarray(c, dtype=np.float64))

    def add_xyz(self, T: float, c3: FloatArray, yaw: float) -> None:
        c = np.zeros((4, 6))
        c[:3] = c3
        c[3, 0] = yaw
        self.add(T, c)

    def copy(self) -> _Build:
        return _Build(list(self.T), list(self.C))

    def trajectory(self) -> PiecewiseQuintic:
        t0 = np.concatenate([[0.0], np.cumsum(self.T)[:-1]])
        return PiecewiseQuintic(t0, self.T, np.asarray(self.C))

    def timeline(self) -> Timeline:
        if not self.T:
            return Timeline(np.zeros(0), np.zeros(0), np.zeros((0, 3, 6)))
        t0 = np.concatenate([[0.0], np.cumsum(self.T)[:-1]])
        return Timeline(t0, np.asarray(self.T), np.asarray(self.C)[:, :3, :])


@dataclass
class SortieContext:
    """What the legs are checked with: ``checker`` (planner.search.kernels.SafetyChecker: its
    ``check(coeffs, T, t0, others, keepouts)``), the scene's safe transit altitude, limits."""

    checker: Any
    z_safe_m: float
    params: PlannerParams
    energy: EnergyParams


def ground_wh(h_m: float, bp: BatteryParams, ep: EnergyParams) -> float:
    """Energy (Wh) of the vertical climb from the launch point to the start point h_m above it
    and of the descent back (constant speeds ``takeoff_mps`` / ``land_mps``)."""
    up = float(power_w([[0.0, 0.0, bp.takeoff_mps]], [[0.0, 0.0, 0.0]], ep)[0])
    down = float(power_w([[0.0, 0.0, -bp.land_mps]], [[0.0, 0.0, 0.0]], ep)[0])
    return (up * h_m / bp.takeoff_mps + down * h_m / bp.land_mps) / 3600.0


def _cumulative_wh(traj: PiecewiseQuintic, ep: EnergyParams, dt_s: float = 0.5
                   ) -> tuple[FloatArray, FloatArray]:
    n = max(2, math.ceil(traj.duration_s / dt_s) + 1)
    t = np.linspace(0.0, traj.duration_s, n)
    pw = power_w(traj.derivative(t, 1), traj.derivative(t, 2), ep)
    cum = np.concatenate([[0.0], np.cumsum((pw[1:] + pw[:-1]) / 2 * np.diff(t))]) / 3600.0
    return t, cum


def _legs(route: list[FloatArray], p0: FloatArray, v0: FloatArray, a0: FloatArray,
          v1: FloatArray, a1: FloatArray, ctx: SortieContext, ramp: bool = False
          ) -> list[tuple[float, FloatArray]] | None:
    """Rest-to-rest legs through ``route`` (the first from state (p0, v0, a0), the last ending
    in state (v1, a1)) as (T, coeffs (3, 6)) per segment; None when infeasible. ``ramp``: a
    moving end gets its own straight braking (accelerating) segment
    (planner.search.kernels.stop_segments' length) and the legs run rest to rest."""
    lim = ctx.params.limits
    head: list[tuple[float, FloatArray]] = []
    tail: list[tuple[float, FloatArray]] = []
    z3 = np.zeros((1, 3))
    if ramp and float(np.linalg.norm(v0)) > 1e-6:
        _, T = stop_segments(p0[None, :], v0[None, :], lim)
        stop = np.asarray(p0 + v0 * float(T[0]) / 2)
        head = [(float(T[0]), quintic_coeffs(p0[None, :], v0[None, :], a0[None, :],
                                             stop[None, :], z3, z3, T)[0])]
        p0, v0, a0 = stop, np.zeros(3), np.zeros(3)
    if ramp and float(np.linalg.norm(v1)) > 1e-6:
        _, T = stop_segments(route[-1][None, :], v1[None, :], lim)
        go = np.asarray(route[-1] - v1 * float(T[0]) / 2)
        tail = [(float(T[0]), quintic_coeffs(go[None, :], z3, z3, route[-1][None, :],
                                             v1[None, :], a1[None, :], T)[0])]
        route = [*route[:-1], go]
        v1, a1 = np.zeros(3), np.zeros(3)
    for t_seg, c in head + tail:
        co = np.zeros((1, 4, 6))
        co[0, :3] = c
        if PiecewiseQuintic([0.0], [t_seg], co).check_limits(lim):
            return None
    out = list(head)
    pos = p0
    for k, target in enumerate(route):
        first, last = k == 0, k == len(route) - 1
        vs, as_ = (v0, a0) if first else (np.zeros(3), np.zeros(3))
        ve, ae = (v1, a1) if last else (np.zeros(3), np.zeros(3))
        dist = float(np.linalg.norm(target - pos))
        if dist < 1e-3 and not (first and np.linalg.norm(vs) > 1e-6) and not (
                last and np.linalg.norm(ve) > 1e-6):
            continue
        n = max(1, math.ceil(dist / 8.0))
        pts = pos + np.linspace(0.0, 1.0, n + 1)[:, None] * (target - pos)
        try:
            leg = min_jerk_through(pts, None, vs, as_, ve, ae, lim)
        except (TrajectoryLimitError, ValueError):
            return None
        if leg.check_limits(lim):
            return None
        for T, c in zip(leg.T_s, leg.coeffs, strict=True):
            out.append((float(T), np.asarray(c)[:3]))
        pos = target
    return out + tail


def _options(a: FloatArray, va: FloatArray, aa: FloatArray, b: FloatArray, vb: FloatArray,
             ab: FloatArray, ctx: SortieContext, rising: bool
             ) -> list[list[tuple[float, FloatArray]]]:
    """Every feasible leg sequence from state a to state b (routes x with / without a braking
    segment), shortest first."""
    out = []
    for route in _routes(a, b, ctx.z_safe_m, rising):
        for ramp in (False, True):
            legs = _legs(route, a, va, aa, vb, ab, ctx, ramp)
            if legs is not None:
                out.append(legs)
    return sorted(out, key=lambda legs: sum(x[0] for x in legs))


def _routes(a: FloatArray, b: FloatArray, z_safe: float, rising: bool) -> list[list[FloatArray]]:
    """Waypoint lists from a to b: direct; over the start point (b when returning, a when
    approaching) first; via the safe altitude."""
    zs = max(z_safe, a[2], b[2])
    if rising:  # approach: a is the start point
        over = [np.array([a[0], a[1], max(a[2], b[2])]), b]
    else:  # return: b is the start point
        over = [np.array([b[0], b[1], max(a[2], b[2])]), b]
    return [[b], over, [np.array([a[0], a[1], zs]), np.array([b[0], b[1], zs]), b]]


def _check(ctx: SortieContext, legs: list[tuple[float, FloatArray]], t0: float,
           others: list[Timeline], kos: list[Keepout]) -> bool:
    if not legs:
        return True
    T = np.array([x[0] for x in legs])
    co = np.array([x[1] for x in legs])
    starts = t0 + np.concatenate([[0.0], np.cumsum(T)[:-1]])
    ok, _, _ = ctx.checker.check(co, T, starts, others, kos)
    return bool(ok.all())


def _hover3(p: FloatArray) -> FloatArray:
    c = np.zeros((3, 6))
    c[:, 0] = p
    return c


__all__ = ["SortieContext", "ground_wh", "shift_coeffs", "slice_segments"]
