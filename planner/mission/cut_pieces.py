"""One vehicle's flight cuts, geometry only (planner.mission.flight_cuts, ``search.cut_flights``):
the breakpoints of a trajectory (its knots and the anchors: start, end, every kept capture), the
elementary pieces between them, and ``Cutter``: the greedy cuts between consecutive anchors (one
quintic between the full states at a run's ends, the shortest on the duration grid within the
refit's limits, or time-priced with ``search.cut_price_time``, that passes the search's safety
test without the other vehicles) and the trajectory assembled with a set of them. The
separation against the other vehicles, which decides which cuts are kept, is
planner.mission.flight_cuts'.

Array contracts: trajectory coefficients (segments, rows, 6) in local time, rows x, y, z, yaw
(metres ENU, radians); states (4,) rows x, y, z, yaw.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.io.planfile import Capture
from planner.params import PlannerParams, VehicleLimits
from planner.search.kernels import Keepout, jerk_energy, quintic_coeffs
from planner.search.safety import SafetyChecker
from planner.traj.trajectory import PiecewiseQuintic, reference_jerk_energy

#: breakpoints (knot and capture times) closer than this are one (seconds)
SAME_TIME_S = 1e-6


def shift_poly(c: FloatArray, tau_s: float) -> FloatArray:
    """Coefficients (r, 6) of p(tau_s + u) in u, for p with coefficients c (r, 6) in tau."""
    n = c.shape[-1]
    out = np.zeros_like(c)
    for k in range(n):
        for i in range(k, n):
            out[:, k] += c[:, i] * math.comb(i, k) * tau_s ** (i - k)
    return out


@dataclass(frozen=True)
class _Piece:
    """An elementary piece of the original trajectory: segment k from tau_a to tau_b."""

    k: int
    tau_a: float
    tau_b: float


def _breakpoints(traj: PiecewiseQuintic, anchors_s: list[float]) -> tuple[FloatArray,
                                                                         list[int]]:
    """Sorted breakpoint times (knots and anchors, merged within SAME_TIME_S) and the index of
    every anchor among them."""
    kt = traj.knot_times_s()
    allt = np.sort(np.concatenate([kt, np.asarray(anchors_s, dtype=np.float64)]))
    keep = np.concatenate([[True], np.diff(allt) > SAME_TIME_S])
    bp = allt[keep]
    idx = [int(np.argmin(np.abs(bp - t))) for t in anchors_s]
    return bp, idx


def _pieces(traj: PiecewiseQuintic, bp: FloatArray) -> list[_Piece]:
    t0 = np.asarray(traj.t0_s)
    out = []
    for a, b in itertools.pairwise(bp):
        k = int(np.clip(np.searchsorted(t0, 0.5 * (a + b), side="right") - 1, 0, len(t0) - 1))
        out.append(_Piece(k, float(a - t0[k]), float(b - t0[k])))
    return out


def _states(traj: PiecewiseQuintic, t_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
    """(p, v, a) (4,) of rows x, y, z, yaw at t_s."""
    st = traj.state_at(t_s)
    return (np.append(st.pos_enu, st.yaw_rad), np.append(st.vel_enu, st.yaw_rate_rps),
            np.append(st.acc_enu, st.yaw_acc_rps2))


class Cutter:
    """The greedy cuts of one vehicle (geometry only: the times do not enter its tests)."""

    def __init__(self, traj: PiecewiseQuintic, caps: list[Capture], params: PlannerParams,
                 safety: SafetyChecker, kos: list[Keepout]) -> None:
        self.traj, self.params, self.safety, self.kos = traj, params, safety, kos
        sp = params.search
        self.interval_s = sp.min_capture_interval_s
        self.grow, self.min_saving = sp.cut_time_grow, sp.cut_min_saving_s
        self.rho_si = (sp.time_price_jref_per_s * reference_jerk_energy(params.limits)
                       if sp.cut_price_time else 0.0)
        anchors = [traj.start_s, *sorted(float(c.t_s) for c in caps), traj.duration_s]
        self.bp, self.anchor_idx = _breakpoints(traj, anchors)
        self.is_capture = np.zeros(len(self.bp), dtype=bool)
        for i in self.anchor_idx[1:-1]:
            self.is_capture[i] = True
        self.pieces = _pieces(traj, self.bp)
        self.st = [_states(traj, float(t)) for t in self.bp]

    def _limits(self, v_a: FloatArray, v_b: FloatArray) -> VehicleLimits:
        from planner.traj.refit import refit_limits

        v = v_a if np.linalg.norm(v_a[:3]) >= np.linalg.norm(v_b[:3]) else v_b
        lim = refit_limits(self.params, v[:3])
        up = max(v_a[2], v_b[2], 0.0) / lim.v_up_mps if lim.v_up_mps else 0.0
        down = max(-v_a[2], -v_b[2], 0.0) / lim.v_down_mps if lim.v_down_mps else 0.0
        xy = max(math.hypot(v_a[0], v_a[1]), math.hypot(v_b[0], v_b[1])) / lim.v_xy_mps
        need = max(up, down, xy)
        if need > 1.0:  # both ends' speeds within the limits (never above the vehicle's)
            f = min(need * 1.02, self.params.limits.v_xy_mps / lim.v_xy_mps)
            lim = lim.model_copy(update={"v_xy_mps": lim.v_xy_mps * f,
                                         "v_up_mps": min(lim.v_up_mps * f,
                                                         self.params.limits.v_up_mps),
                                         "v_down_mps": min(lim.v_down_mps * f,
                                                           self.params.limits.v_down_mps)})
        return lim

    def piece(self, i: int, j: int, t_lo_s: float) -> tuple[FloatArray, float] | None:
        """One quintic (4, 6) from breakpoint i's state to j's and its duration, or None."""
        (p0, v0, _), (p1, v1, _) = self.st[i], self.st[j]
        t_hi = float(self.bp[j] - self.bp[i]) - self.min_saving
        lim = self._limits(v0, v1)
        dist = float(np.linalg.norm(p1[:3] - p0[:3]))
        dur_s = max(dist / self.params.limits.v_xy_mps, self.params.limits.min_segment_s,
                    t_lo_s)
        while dur_s <= t_hi:
            C = self._quintic(i, j, dur_s)
            if not PiecewiseQuintic([0.0], [dur_s], C[None]).check_limits(lim):
                tries = [(C, dur_s)]
                if self.rho_si > 0:  # the priced one first, else the shortest
                    tries.insert(0, self._priced(i, j, C, dur_s, t_hi, lim))
                for c, t in tries:
                    if bool(self.safety.check(c[None, :3, :], np.array([t]), 0.0, [],
                                              self.kos)[0][0]):
                        return c, t
                return None
            dur_s *= self.grow
        return None

    def _quintic(self, i: int, j: int, dur_s: float) -> FloatArray:
        """The quintic (4, 6) from breakpoint i's state to j's in dur_s."""
        (p0, v0, a0), (p1, v1, a1) = self.st[i], self.st[j]
        return quintic_coeffs(p0[None], v0[None], a0[None], p1[None], v1[None], a1[None],
                              np.array([dur_s]))[0]

    def _priced(self, i: int, j: int, C: FloatArray, dur_s: float, t_hi_s: float,
                lim: VehicleLimits) -> tuple[FloatArray, float]:
        """``cut_price_time``: from the shortest duration within the limits (C, dur_s) on up the
        grid while J + rho T falls (at most ``time_price_max_stretch`` x dur_s, at most
        t_hi_s, within ``lim``): the cheapest quintic and its duration."""
        def cost(c: FloatArray, t: float) -> float:
            return float(jerk_energy(c[None, :3, :], np.array([t]))[0]) + self.rho_si * t

        best, best_t, best_cost = C, dur_s, cost(C, dur_s)
        t_max = min(t_hi_s, dur_s * self.params.search.time_price_max_stretch)
        t = dur_s * self.grow
        while t <= t_max:
            c = self._quintic(i, j, t)
            k = cost(c, t)
            if k >= best_cost or PiecewiseQuintic([0.0], [t], c[None]).check_limits(lim):
                break
            best, best_t, best_cost = c, t, k
            t *= self.grow
        return best, best_t

    def cuts(self) -> list[tuple[int, int, FloatArray, float]]:
        """Greedy cuts (i, j, coeffs, T) in time order, within each pair of anchors."""
        out = []
        for a, b in itertools.pairwise(self.anchor_idx):
            photos = bool(self.is_capture[a] and self.is_capture[b])
            s, elapsed = a, 0.0  # new seconds from anchor a to breakpoint s
            while s < b - 1:
                done = False
                for e in range(b, s + 1, -1):
                    after = float(self.bp[b] - self.bp[e])  # the original time after e
                    lo = self.interval_s - elapsed - after if photos else 0.0
                    got = self.piece(s, e, lo)
                    if got is not None:
                        out.append((s, e, got[0], got[1]))
                        elapsed += got[1]
                        s, done = e, True
                        break
                if not done:
                    elapsed += float(self.bp[s + 1] - self.bp[s])
                    s += 1
        return out

    def assemble(self, cuts: list[tuple[int, int, FloatArray, float]]
                 ) -> tuple[PiecewiseQuintic, FloatArray]:
        """The trajectory with ``cuts`` and the new time of every breakpoint (len(bp),)."""
        C0 = np.asarray(self.traj.coeffs)
        by_start = {c[0]: c for c in cuts}
        segs: list[tuple[float, FloatArray]] = []
        new_t = np.zeros(len(self.bp))
        t = new_t[0] = float(self.bp[0])
        i, run = 0, None  # run: [k, tau_a, tau_b] of uncut pieces of one segment
        n = len(self.pieces)
        while i < n:
            if i in by_start:
                if run is not None:
                    segs.append(self._orig(C0, run))
                    run = None
                _, j, C, T = by_start[i]
                segs.append((T, C))
                for m in range(i + 1, j + 1):  # knots inside a cut are gone
                    new_t[m] = t + T
                t += T
                i = j
                continue
            pc = self.pieces[i]
            if run is not None and run[0] == pc.k:
                run[2] = pc.tau_b
            else:
                if run is not None:
                    segs.append(self._orig(C0, run))
                run = [pc.k, pc.tau_a, pc.tau_b]
            t += pc.tau_b - pc.tau_a
            new_t[i + 1] = t
            i += 1
        if run is not None:
            segs.append(self._orig(C0, run))
        T_s = np.array([s[0] for s in segs])
        t0 = float(self.bp[0]) + np.concatenate([[0.0], np.cumsum(T_s)[:-1]])
        return PiecewiseQuintic(t0, T_s, np.stack([s[1] for s in segs])), new_t

    @staticmethod
    def _orig(C0: FloatArray, run: list[Any]) -> tuple[float, FloatArray]:
        k, ta, tb = int(run[0]), float(run[1]), float(run[2])
        c = C0[k] if ta == 0.0 else shift_poly(C0[k], ta)
        return tb - ta, c


__all__ = ["SAME_TIME_S", "Cutter", "shift_poly"]
