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
- **separation**: everything after a cut is flown earlier, so the cuts of each vehicle (the
  longest uncut flight last, h-order13) are decided in time order on the flight from each
  to the next, tested against the others' final timelines (the same test, the planned
  separation): kept when that passes, else left out, else one earlier kept cut undone, the
  latest whose undoing alone clears the conflict, else the last kept one
  (``_in_time_order``); then the vehicle is tested whole, and the last cut before the first
  failing segment is undone until it passes (a failure before any cut: the vehicle keeps its
  trajectory, and if that fails against the others' cut ones, every vehicle keeps its own:
  the plan is the uncut one).

Where no cut is made the search's segments are kept as they were (the uncut pieces of one
segment joined again). The geometry of one vehicle's cuts (breakpoints, pieces, the cut
quintics and the assembly) is planner.mission.cut_pieces; this module decides which are
kept. The plan's validity check (planner.yardstick.evaluate) then runs on the result as on
any plan.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.io.planfile import Capture
from planner.mission.cut_pieces import SAME_TIME_S, Cutter
from planner.params import PlannerParams
from planner.search.kernels import Keepout, Timeline
from planner.search.safety import SafetyChecker
from planner.traj.trajectory import PiecewiseQuintic

log = logging.getLogger(__name__)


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


def _in_time_order(cutter: Cutter, cands: list[tuple[int, int, FloatArray, float]],
                   safety: SafetyChecker, others: list[Timeline], kos: list[Keepout]
                   ) -> tuple[list[tuple[int, int, FloatArray, float]], int]:
    """The cuts ``cands`` (in time order) decided one by one on the flight from a cut's start
    to the next one's, with the cuts kept before it, against ``others`` (the safety test): the
    cut is kept when that stretch passes with it, else left out when it passes without it, else
    (the earlier cuts moved it into another vehicle's way) one kept cut is undone, the latest
    whose undoing alone lets the flight from it to the end of this stretch pass (with this cut,
    else without), so a conflict costs one cut where one suffices (h-order13); only when no
    single one does is the last kept cut undone and its stretch decided again; -> (kept,
    refused: how many were left out or undone)."""
    kept: list[int] = []
    refused: set[int] = set()
    n_refused = 0

    def stretch(idx: list[int], first: int, n: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """(coeffs, T_s, t0_s) of the flight with cuts ``idx`` from cut ``first``'s start to
        cut n+1's."""
        new, new_t = cutter.assemble([cands[k] for k in idx])
        t_lo = float(new_t[cands[first][0]]) - SAME_TIME_S
        t_hi = float(new_t[cands[n + 1][0]]) if n + 1 < len(cands) else new.duration_s
        t0 = np.asarray(new.t0_s)
        sel = np.flatnonzero((t0 >= t_lo) & (t0 < t_hi - SAME_TIME_S))
        return np.asarray(new.coeffs)[sel, :3, :], np.asarray(new.T_s)[sel], t0[sel]

    def safe(c: FloatArray, T: FloatArray, t0: FloatArray) -> bool:
        return bool(safety.check(c, T, t0, others, kos)[0].all())

    def passes(idx: list[int], first: int, n: int) -> bool:
        """The flight with cuts ``idx`` passes from cut ``first``'s start to cut n+1's."""
        return safe(*stretch(idx, first, n))

    def saving_s(k: int) -> float:
        i, j, _, T = cands[k]
        return float(cutter.bp[j] - cutter.bp[i]) - T

    def one_undo(n: int) -> tuple[int, bool] | None:
        """(position in ``kept`` of the cut to undo, keep cut n) or None. Undoing kept cut k
        moves stretch n later by k's saving: that shifted stretch is tested first, the
        flight from k on (assembled) only where it passes."""
        ways = [True, False] if n not in refused else [False]
        got = {w: stretch([*kept, n] if w else kept, n, n) for w in ways}
        for pos in range(len(kept) - 1, -1, -1):
            rest = kept[:pos] + kept[pos + 1:]
            for w in ways:
                c, T, t0 = got[w]
                if safe(c, T, t0 + saving_s(kept[pos])) and passes(
                        [*rest, n] if w else rest, kept[pos], n):
                    return pos, w
        return None

    n = 0
    while n < len(cands):
        if n not in refused and passes([*kept, n], n, n):
            kept.append(n)
        elif passes(kept, n, n):
            n_refused += 1
        elif kept and (got := one_undo(n)) is not None:
            refused.add(kept.pop(got[0]))
            n_refused += 1
            if got[1]:
                kept.append(n)
            else:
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


def _cut_one(cutter: Cutter, cands: list[tuple[int, int, FloatArray, float]],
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
    cutters = [Cutter(traj, caps, params, safety,
                       [k for j, k in enumerate(keepouts) if j != vi])
               for vi, (traj, caps) in enumerate(zip(trajs, photos, strict=True))]
    cands = [c.cuts() for c in cutters]
    best: list[_Cut | None] = [None] * len(trajs)
    out_t = list(trajs)
    # the longest (uncut) flight decided last, against the others' final cut flights: it sets
    # the mission time, and so meets its conflicts on the flights actually flown (h-order13;
    # measured: docs/benchmarks.md "Photos at matched coverage XI")
    order = sorted(range(len(trajs)), key=lambda v: trajs[v].duration_s)
    for rnd in range(params.search.cut_rounds):
        for vi in order:
            cutter = cutters[vi]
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


def _near(cutter: Cutter, new_t: FloatArray, t_s: float) -> float:
    """The new time of the breakpoint at the original time t_s."""
    return float(new_t[int(np.argmin(np.abs(cutter.bp - t_s)))])


__all__ = ["CutReport", "cut_flights"]
