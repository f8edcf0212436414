"""Exchanges after the split pruning: two photos out, one back in (issue 13, part 2: "no more
photos than TSP for the same coverage"; h-econ13).

The split pass (planner.mission.prune_captures, "coverage_split") removes photos one at a time,
greedily, and stops at the first removal the guard half refuses. A greedy removal order is not
the smallest set: a photo it removed early may, put back, make two of the kept ones redundant.
This pass searches for such exchanges, over the photos the split pass started from (``pool``:
every one of them flown through, on its trajectory's heading, the camera interval kept among
them, so any subset of them is a valid set of triggers):

    for each photo c the split pass removed, by the choose half's samples it would bring to
    h' >= good_h, most first: put c back; then remove, one at a time, the kept photo whose
    removal uncovers the fewest choose-half samples (ties: the least h' lost, as the split
    pass), as long as the choose half's count at
    h' >= good_h stays at least what it was before c came back. Two or more removed: the
    exchange is a candidate (one photo fewer, or more); fewer: undone.

Only the choose half decides (the samples the split pass chose on); the guard half is read
once per exchange, as the split pass reads it: the pass stops at the first exchange that would
take the guard half's share at h' >= good_h below the target (that exchange undone). So the
pass never adds a photo (every kept exchange removes at least one more than it puts back) and
never leaves the guard half below the target (nor below its share before, when the input is
already short of it). The matching rule of the pruning holds too: no removal leaves a kept
photo with fewer than min(``prune_min_partners``, its partners at the start) partners among
the kept ones. Up to ``swap_rounds`` sweeps over the removed photos, fewer when a sweep finds
no exchange.

State: every (point, photo) observation of the pool, sorted by point, as the pruning's
``_Observations``, with g (N,) the sum of the pair terms w (eq. 1-4) of each observation with
the kept observations of its point, for kept and removed photos alike: h(s) is half the sum of
g over s's kept observations, putting a photo back adds its g, removing one subtracts it, and
both update the g of the point's other observations (exact, so an exchange undone restores
the state up to float rounding).

Array contracts: captures as planner.io.planfile.Capture; samples as
planner.recon.visibility.SampleSet; choose / guard (n_samples,) bool halves
(planner.mission.prune_captures.guard_half).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import asdict, dataclass

import numpy as np
from scipy import sparse

from planner.arrays import BoolArray, IntArray
from planner.io.planfile import Capture
from planner.mission.prune_captures import _EPS_H, _Observations, _partners, guard_half
from planner.mission.stereo_partners import restrict_to_stereo
from planner.params import ReconParams, SearchParams
from planner.recon.camera import Camera
from planner.recon.heuristic import h_prime_of
from planner.recon.visibility import Visibility

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SwapReport:
    """What the pass did: photos kept before / after, the pool it chose from, exchanges made
    (each one photo fewer or more), whether the guard half stopped it, sweeps, and the share of
    the planner's samples at h' >= good_h before / after, the guard half's, and its CPU time."""

    n_before: int
    n_after: int
    n_pool: int
    exchanges: int
    stopped_by_guard: bool
    sweeps: int
    coverage_before: float
    coverage_after: float
    guard_before: float
    guard_after: float
    cpu_s: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


class _SwapState(_Observations):
    """The pruning's observations with g kept for every observation (module docstring)."""

    def __init__(self, captures: list[Capture], camera: Camera, visibility: Visibility,
                 params: ReconParams, kept: BoolArray) -> None:
        super().__init__(captures, camera, visibility, params)
        self.g = self.h0.copy()  # every photo kept: g is h0
        self.kept = np.ones(len(captures), dtype=bool)
        for k in np.flatnonzero(~kept):
            self.toggle(int(k))

    def points_of(self, k: int) -> IntArray:
        return np.asarray(self.pt[self.of_view[k]], dtype=np.int64)

    def toggle(self, k: int) -> None:
        """Photo k out when kept, back in when not: h and every g of its points updated."""
        obs = self.of_view[k]
        if obs.size == 0:
            self.kept[k] = not self.kept[k]
            return
        sign = -1.0 if self.kept[k] else 1.0
        p = self.pt[obs]
        self.h[p] += sign * self.g[obs]
        self.alive[obs] = sign > 0
        self.kept[k] = sign > 0
        lo, hi = self.ptr[p], self.ptr[p + 1]
        n = hi - lo
        own = np.repeat(obs, n)
        other = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
        ok = other != own
        own, other = own[ok], other[ok]
        if own.size:
            np.add.at(self.g, other, sign * self._w(own, other))

    def loss_if_removed(self, k: int) -> tuple[IntArray, np.ndarray, np.ndarray]:
        """(points, h' now, h' without photo k) of kept photo k's points."""
        obs = self.of_view[k]
        p = self.pt[obs]
        hb = self.h[p]
        return p, h_prime_of(hb, self.params), h_prime_of(hb - self.g[obs], self.params)

    def gain_if_added(self, k: int) -> tuple[IntArray, np.ndarray, np.ndarray]:
        """(points, h' now, h' with photo k) of removed photo k's points."""
        obs = self.of_view[k]
        p = self.pt[obs]
        hb = self.h[p]
        return p, h_prime_of(hb, self.params), h_prime_of(hb + self.g[obs], self.params)


def swap_captures(kept: list[list[Capture]], pool: list[list[Capture]], camera: Camera,
                  visibility: Visibility, recon: ReconParams, search: SearchParams,
                  target: float) -> tuple[list[list[Capture]], SwapReport]:
    """The photos of every vehicle (time order) after the exchanges (module docstring) and the
    pass's report. kept[i] must be a subset of pool[i] (the split pass's output and input, the
    same Capture objects or equal ones); target: the guard half's share at h' >= good_h kept.
    visibility: the planner's samples (never held-out)."""
    cpu0_s = time.process_time()
    flat = [c for caps in pool for c in caps]
    owner = np.repeat(np.arange(len(pool)), [len(c) for c in pool])
    keys = [{_key(c) for c in caps} for caps in kept]
    in_kept = np.array([_key(c) in keys[int(owner[i])] for i, c in enumerate(flat)], dtype=bool)
    if int(in_kept.sum()) != sum(map(len, kept)):
        raise ValueError("swap_captures: every kept photo must be one of the pool's")
    n_samples = visibility.n_samples
    guard = guard_half(n_samples)
    choose = ~guard
    good = recon.good_h - _EPS_H
    st = _SwapState(flat, camera, visibility, recon, in_kept)
    cov = h_prime_of(st.h, recon) >= good
    n_guard = int(np.count_nonzero(guard))
    guard0 = int(np.count_nonzero(cov & guard))
    min_guard = min(guard0, math.ceil(target * n_guard))
    n_choose = int(np.count_nonzero(cov & choose))
    cov_before = float(np.count_nonzero(cov)) / max(n_samples, 1)
    n0 = int(in_kept.sum())
    part = restrict_to_stereo(_partners(st, len(flat), search.prune_min_overlap), flat, st.view,
                              st.d, search)
    counts = _PartnerCounts(part, in_kept)
    need = np.minimum(counts.n, search.prune_min_partners)

    def uncovered(k: int) -> tuple[int, float]:
        """The choose-half samples removing kept photo k takes below good_h, and the h' they
        lose."""
        p, hb, ha = st.loss_if_removed(k)
        on = choose[p]
        hb, ha = hb[on], ha[on]
        return int(np.count_nonzero((hb >= good) & (ha < good))), float((hb - ha).sum())

    def removable(k: int) -> bool:
        m = counts.mates(k, st.kept)
        return not bool(np.any(counts.n[m] - 1 < need[m]))

    def toggle(k: int) -> None:
        counts.toggle(k, bool(st.kept[k]))
        st.toggle(k)

    exchanges, sweeps, stopped = 0, 0, False
    while sweeps < search.swap_rounds and not stopped:
        sweeps += 1
        found = 0
        out_now = np.flatnonzero(~st.kept)
        gains = []
        for k in out_now:
            p, hb, ha = st.gain_if_added(int(k))
            gains.append(int(np.count_nonzero((hb < good) & (ha >= good) & choose[p])))
        order = out_now[np.argsort(-np.asarray(gains, dtype=np.int64), kind="stable")]
        for c in map(int, order):
            if st.kept[c]:
                continue
            toggle(c)
            p_c = st.points_of(c)
            n_choose_c = n_choose + _delta(st, p_c, cov, choose, good)
            removed: list[int] = []
            _refresh(st, p_c, cov, good)
            near = _neighbours(st, p_c, c)
            while True:
                best: tuple[tuple[int, float], int] | None = None
                for a in near:
                    a = int(a)
                    if not st.kept[a]:
                        continue
                    lc, hl = uncovered(a)
                    if n_choose_c - lc < n_choose:
                        continue
                    if best is None or (lc, hl) < best[0]:
                        best = ((lc, hl), a)
                if best is None or not removable(best[1]):
                    break
                a = best[1]
                toggle(a)
                _refresh(st, st.points_of(a), cov, good)
                n_choose_c -= best[0][0]
                removed.append(a)
            if len(removed) >= 2 and int(np.count_nonzero(cov & guard)) < min_guard:
                stopped = True  # the guard half refuses: undo it, and stop (module docstring)
            if len(removed) < 2 or stopped:
                for a in reversed(removed):
                    toggle(a)
                    _refresh(st, st.points_of(a), cov, good)
                toggle(c)
                _refresh(st, p_c, cov, good)
                if stopped:
                    break
                continue
            n_choose = int(np.count_nonzero(cov & choose))
            exchanges += 1
            found += 1
        if found == 0:
            break
    out: list[list[Capture]] = [[] for _ in pool]
    for i in np.flatnonzero(st.kept):
        out[int(owner[i])].append(flat[int(i)])
    cov = h_prime_of(st.h, recon) >= good
    rep = SwapReport(n0, int(st.kept.sum()), len(flat), exchanges, stopped, sweeps, cov_before,
                     float(np.count_nonzero(cov)) / max(n_samples, 1), guard0 / max(n_guard, 1),
                     float(np.count_nonzero(cov & guard)) / max(n_guard, 1),
                     time.process_time() - cpu0_s)
    log.info("capture exchanges: %d -> %d photos (%d exchanges, pool %d), %.1f s CPU",
             rep.n_before, rep.n_after, exchanges, rep.n_pool, rep.cpu_s)
    return out, rep


class _PartnerCounts:
    """Each pool photo's match partners among the kept photos, kept or removed itself: n (N,)
    int64, for the matching rule (``removable``). part: (N, N) bool csr, the partner matrix
    (planner.mission.prune_captures._partners, symmetric); kept: (N,) bool, the photos kept at
    the start. A removed photo's count follows its partners' toggles too: it is read again
    when the photo is put back (before, only kept photos' counts were updated, and a photo put
    back carried the count of when it was removed)."""

    def __init__(self, part: sparse.csr_matrix, kept: BoolArray) -> None:
        self.part = sparse.csr_matrix(part)
        self.n = np.asarray(self.part[:, np.flatnonzero(kept)].sum(axis=1)).ravel().astype(
            np.int64)

    def partners(self, k: int) -> IntArray:
        return np.asarray(self.part.indices[self.part.indptr[k]:self.part.indptr[k + 1]],
                          dtype=np.int64)

    def mates(self, k: int, kept: BoolArray) -> IntArray:
        """Photo k's partners among the kept photos."""
        m = self.partners(k)
        return m[kept[m]]

    def toggle(self, k: int, was_kept: bool) -> None:
        """Photo k out (``was_kept``) or back in: every partner's count, kept or not."""
        self.n[self.partners(k)] += -1 if was_kept else 1


def _key(c: Capture) -> tuple[float, float, float, float, float]:
    p = c.pos_enu
    return (float(c.t_s), float(p[0]), float(p[1]), float(p[2]), float(c.gimbal_pitch_rad))


def _neighbours(st: _SwapState, points: IntArray, c: int) -> IntArray:
    """The kept photos that see any of ``points``, but c."""
    lo, hi = st.ptr[points], st.ptr[points + 1]
    n = hi - lo
    idx = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
    v = st.view[idx[st.alive[idx]]]
    v = np.unique(v)
    return np.asarray(v[v != c], dtype=np.int64)


def _delta(st: _SwapState, points: IntArray, cov: BoolArray, half: BoolArray,
           good: float) -> int:
    now = h_prime_of(st.h[points], st.params) >= good
    return int(np.count_nonzero(now & half[points])) - int(np.count_nonzero(cov[points]
                                                                            & half[points]))


def _refresh(st: _SwapState, points: IntArray, cov: BoolArray, good: float) -> None:
    cov[points] = h_prime_of(st.h[points], st.params) >= good


__all__ = ["SwapReport", "swap_captures"]
