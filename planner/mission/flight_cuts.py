"""Flights cut after the pruning (``search.cut_flights``; issue 13 part 2, h-short13; our
choice, the paper has no such step).

The capture pruning and re-aiming (planner.mission.plan_assembly) remove and move photos but
leave the trajectories as the search grew them: a vehicle still flies every node of its path,
also those whose photos are gone, and every transit knot between two photos. This pass
shortens each vehicle's trajectory between the photos it keeps:

- **anchors**: the trajectory's start and end and the time of every kept capture; each keeps
  its full state (position, velocity, acceleration, heading, yaw rate and acceleration), so a
  kept photo is taken at its planned pose (position, yaw; the gimbal pitch is the capture's
  own) and the trajectory stays C2;
- **cuts**: between two consecutive anchors the trajectory passes the search's knots; a run of
  them (from an anchor or a knot to a later knot or the next anchor) is replaced by one quintic
  from the state at its start to the state at its end (planner.search.kernels.quintic_coeffs,
  the heading row likewise), with the shortest duration on a geometric grid (factor
  ``cut_time_grow``, from the straight line at the speed limit) that keeps the refit's limits
  (planner.traj.refit.refit_limits, raised to cover both end speeds) and saves at least
  ``cut_min_saving_s``; greedy, the farthest end first; a cut must pass the search's safety
  test (planner.search.safety.SafetyChecker: clearance and the other vehicles' launch
  columns). Between two photos the new flight keeps the camera's interval
  (``min_capture_interval_s``). ``cut_price_time`` (off; h-cut13b): the duration then goes on
  up the grid while J + rho T falls (the refit's ``price_time`` rule and rho), tried first;
- **separation**: everything after a cut is flown earlier, so the cuts of each vehicle (in
  vehicle order) are decided in time order on the flight from each to the next, tested
  against the others' final timelines (the same test, the planned separation): kept when that
  passes, else left out, else the last kept cut undone (``_in_time_order``); then the vehicle
  is tested whole, and the last cut before the first failing segment is undone until it
  passes (a
  failure before any cut: the vehicle keeps its trajectory, and if that fails against the
  others' cut ones, every vehicle keeps its own: the plan is the uncut one).

Where no cut is made the search's segments are kept as they were (the uncut pieces of one
segment joined again). The plan's validity check (planner.yardstick.evaluate) then runs on the
result as on any plan.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.io.planfile import Capture
from planner.params import PlannerParams, VehicleLimits
from planner.search.kernels import Keepout, Timeline, jerk_energy, quintic_coeffs
from planner.search.safety import SafetyChecker
from planner.traj.trajectory import PiecewiseQuintic, reference_jerk_energy

log = logging.getLogger(__name__)

#: breakpoints (knot and capture times) closer than this are one (seconds)
SAME_TIME_S = 1e-6


@dataclass
class CutReport:
    """What the pass did: per vehicle, cuts kept, knots they removed, seconds saved, cuts
    refused by the time-ordered separation test and undone by the whole one; ``kept_uncut``:
    the plan's trajectories left as they were."""

    cuts: list[int] = field(default_factory=list)
    knots_removed: list[int] = field(default_factory=list)
    saved_s: list[float] = field(default_factory=list)
    undone: list[int] = field(default_factory=list)
    refused: list[int] = field(default_factory=list)
    kept_uncut: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {"cuts": self.cuts, "knots_removed": self.knots_removed,
                "saved_s": [round(s, 3) for s in self.saved_s], "undone": self.undone,
                "refused": self.refused, "kept_uncut": self.kept_uncut}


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


class _Cutter:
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


def _timeline(traj: PiecewiseQuintic) -> Timeline:
    return Timeline(np.asarray(traj.t0_s), np.asarray(traj.T_s),
                    np.asarray(traj.coeffs)[:, :3, :])


def _first_unsafe_s(traj: PiecewiseQuintic, safety: SafetyChecker, others: list[Timeline],
                    kos: list[Keepout]) -> float | None:
    """Start time of the first segment the safety test refuses (None: all pass)."""
    ok = safety.check(np.asarray(traj.coeffs)[:, :3, :], np.asarray(traj.T_s),
                      np.asarray(traj.t0_s), others, kos)[0]
    bad = np.flatnonzero(~ok)
    return float(traj.t0_s[bad[0]]) if bad.size else None


def _in_time_order(cutter: _Cutter, cands: list[tuple[int, int, FloatArray, float]],
                   safety: SafetyChecker, others: list[Timeline], kos: list[Keepout]
                   ) -> tuple[list[tuple[int, int, FloatArray, float]], int]:
    """The cuts ``cands`` (in time order) decided one by one on the flight from a cut's start
    to the next one's, with the cuts kept before it, against ``others`` (the safety test): the
    cut is kept when that stretch passes with it, else left out when it passes without it, else
    (the earlier cuts moved it into another vehicle's way) the last kept cut is undone and its
    stretch decided again; -> (kept, refused: how many were left out or undone)."""
    kept: list[int] = []
    refused: set[int] = set()
    n_refused = 0

    def passes(idx: list[int], n: int) -> bool:
        new, new_t = cutter.assemble([cands[k] for k in idx])
        t_lo = float(new_t[cands[n][0]]) - SAME_TIME_S
        t_hi = float(new_t[cands[n + 1][0]]) if n + 1 < len(cands) else new.duration_s
        t0 = np.asarray(new.t0_s)
        sel = np.flatnonzero((t0 >= t_lo) & (t0 < t_hi - SAME_TIME_S))
        return bool(safety.check(np.asarray(new.coeffs)[sel, :3, :], np.asarray(new.T_s)[sel],
                                 t0[sel], others, kos)[0].all())

    n = 0
    while n < len(cands):
        if n not in refused and passes([*kept, n], n):
            kept.append(n)
        elif passes(kept, n):
            n_refused += 1
        elif kept:  # back to the last kept cut, without it
            n = kept.pop()
            refused.add(n)
            n_refused += 1
            continue
        else:  # the stretch fails with no cut before it: left to the whole test
            n_refused += 1
        n += 1
    return [cands[k] for k in kept], n_refused


@dataclass
class _Cut:
    """One vehicle's cut flight: the trajectory, its breakpoints' new times, its cuts."""

    traj: PiecewiseQuintic
    new_t: FloatArray
    cuts: list[tuple[int, int, FloatArray, float]]
    refused: int
    undone: int


def _cut_one(cutter: _Cutter, cands: list[tuple[int, int, FloatArray, float]],
             safety: SafetyChecker, others: list[Timeline]) -> _Cut | None:
    """The vehicle's flight with the cuts of ``cands`` that pass against ``others``
    (``_in_time_order``, then the whole test with cuts undone), or None when even the uncut
    flight fails the whole test."""
    kos = cutter.kos
    cuts, refused = _in_time_order(cutter, cands, safety, others, kos)
    undone = 0
    while True:
        new, new_t = (cutter.assemble(cuts) if cuts
                      else (cutter.traj, np.asarray(cutter.bp, dtype=np.float64)))
        t_bad = _first_unsafe_s(new, safety, others, kos)
        if t_bad is None:
            return _Cut(new, new_t, cuts, refused, undone)
        before = [c for c in cuts if new_t[c[0]] <= t_bad + SAME_TIME_S]
        if not cuts:
            return None
        if before:
            cuts.remove(before[-1])
        else:  # a failure before any cut: not this pass's
            cuts = []
        undone += 1


def cut_flights(trajs: list[PiecewiseQuintic], photos: list[list[Capture]],
                keepouts: list[Keepout], params: PlannerParams, safety: SafetyChecker
                ) -> tuple[list[PiecewiseQuintic], list[list[Capture]], CutReport]:
    """The trajectories cut between their kept captures and the captures at their new times
    (see the module docstring). keepouts[i]: vehicle i's launch column (the others keep away
    from it). ``search.cut_rounds`` rounds over the vehicles: from the second on, a vehicle's
    cuts are decided again against the others' cut flights (a vehicle ahead of it that now
    flies earlier may let it through), kept when shorter. Returns the inputs unchanged
    (``kept_uncut``) when the first round cannot make the plan safe."""
    rep = CutReport()
    cutters = [_Cutter(traj, caps, params, safety,
                       [k for j, k in enumerate(keepouts) if j != vi])
               for vi, (traj, caps) in enumerate(zip(trajs, photos, strict=True))]
    cands = [c.cuts() for c in cutters]
    best: list[_Cut | None] = [None] * len(trajs)
    out_t = list(trajs)
    for rnd in range(params.search.cut_rounds):
        for vi, cutter in enumerate(cutters):
            others = [_timeline(t) for j, t in enumerate(out_t) if j != vi]
            got = _cut_one(cutter, cands[vi], safety, others)
            if got is None and rnd == 0:
                log.info("flight cuts: vehicle %d fails against the others' cut flights; the "
                         "plan kept uncut", vi)
                rep.kept_uncut = True
                return list(trajs), [list(c) for c in photos], rep
            old = best[vi]
            if got is not None and (old is None or got.traj.duration_s < old.traj.duration_s):
                best[vi], out_t[vi] = got, got.traj
    out_c = []
    for cutter, traj, caps, b in zip(cutters, trajs, photos, best, strict=True):
        assert b is not None
        times = {round(float(cutter.bp[i]), 9): float(b.new_t[i]) for i in cutter.anchor_idx}
        out_c.append([Capture(times.get(round(float(c.t_s), 9), _near(cutter, b.new_t, c.t_s)),
                              c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad) for c in caps])
        rep.cuts.append(len(b.cuts))
        rep.knots_removed.append(sum(j - i - 1 for i, j, *_ in b.cuts))
        rep.saved_s.append(traj.duration_s - b.traj.duration_s)
        rep.undone.append(b.undone)
        rep.refused.append(b.refused)
    return out_t, out_c, rep


def _near(cutter: _Cutter, new_t: FloatArray, t_s: float) -> float:
    """The new time of the breakpoint at the original time t_s."""
    return float(new_t[int(np.argmin(np.abs(cutter.bp - t_s)))])


__all__ = ["CutReport", "cut_flights", "shift_poly"]
