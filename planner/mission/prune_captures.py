"""Post-planning pruning of redundant photos (issue 13, part 2: no more photos than TSP).

The search and the mid-segment rule choose each photo greedily, when it is taken, by its marginal
gain on the photos before it (planner.recon.capture_gain). Later photos often see the same
surface again from similar places, so a photo that was worth taking when it was taken can be
redundant once the mission is complete. A photogrammetry planner therefore thins the finished
set (uavmvs and Smith et al. 2018 do the same after their view selection): this pass removes, one
by one, the photos whose removal leaves every surface point's reconstructability where the
mission needs it, and keeps every remaining photo matchable.

What is kept, for every one of the planner's own surface samples s (``prep.samples``; never
the held-out samples of planner.yardstick.holdout, which stay an independent yardstick):

    h'_after(s) >= min(h'_before(s), keep_h) - slack_h     (slack_h: ``prune_slack_h``)

with h' of eq. 5-6 computed over *every* pair of the remaining photos that see s (the paper's
h; the planning-time ReconState stores at most ``max_obs_per_point`` observations per point, a
shortcut that only matters for points already near h_max). keep_h is
``SearchParams.prune_keep_h`` (None: ``capture_gain_cap_h``, else ``good_h``): above it a point
gains nothing from another photo (the capture-gain rule's cap), so a point at h' >= keep_h
stays there and a point below it loses nothing (both up to the slack; with slack 0 only 3-5 %
of the photos go: nearly every photo pairs with some point just above good_h). Points below
``prune_protect_h`` (when set) are not protected. A coverage guard on top: the share of points
at h' >= good_h never falls below ``recon.target_fraction`` (nor below its value before the
pass when that is already short of it), so a complete plan stays complete. The paper's pairing
needs are inside h': a pair counts only with enough parallax (w1: alpha > alpha1 = 11.25 deg),
not too much (w2: alpha2 = 45 deg), close enough (w3) and not too oblique (cos theta).

Objectives (``SearchParams.prune_objective``): "floor" (default) is the per-sample rule above;
"coverage" aims at the metric itself: no per-sample floor, only the coverage guard (the share
at h' >= good_h, ``target_fraction`` or the caller's ``min_coverage``), and the photos that
would uncover the fewest points (h' falling below good_h) go first, ties by the least h' lost.
On castle it removes more photos for the same share of the planner's samples (793 against 870)
but keeps less held-out coverage per photo (docs/benchmarks.md, Part 2): points left just at
good_h on the planner's samples have fresh neighbours just below it. It serves the
equal-coverage comparison (planner.mission.equal_coverage).

"coverage_split" (the second pass of ``prune_split_pass``; issue 13 part 2, h-photo13): the
coverage objective chosen on one fixed pseudo-random half of the planner's samples and stopped,
at its first refusal, when the other half's share at h' >= good_h would fall below the target:
the stop is read on samples the removals were not chosen on, so it cannot fit them the way the
coverage objective fits its own (h-photo11: pruned to 92 % of the planner's samples, 90.3-90.9 %
of the held-out ones). It only has room when the plan covers more than the target (the guard
half starts at the plan's share): measured on the ``group_stop`` plans it removes 19-23 % of
their photos at held-out h' >= 12 above TSP's (docs/benchmarks.md, h-photo13); the planner's
samples were searched on, both halves, so neither is as fresh as the yardstick's.

Group floors (``SearchParams.prune_group_floor``, off by default; issue 15, h-wall15): given
each sample's surface group (``labels``, planner.recon.surface_groups' labels, -1 for none),
a removal is also refused when it would take a group's count of samples at h' >= good_h below
min(its count before the pass, ceil(floor x its size)): the global guard keeps the plan's share,
this keeps it spread over the buildings' faces (a refusal skips that photo, in every objective,
the split pass included: the floor is a constraint on the photo, not the split pass's stop).

Matching (the reconstruction needs overlapping images, not only good pairs per point): two
photos are *match partners* when each shares at least ``prune_min_overlap`` of the samples it
sees with the other; a removal is refused if it would leave a remaining photo with fewer than
min(``prune_min_partners``, its partners before pruning) partners.

Order: lazy greedy, the photo whose removal lowers sum_s h'(s) least first (photos over
saturated points first); each candidate is re-scored on the current set before it is removed
and put back in the queue if it is no longer the least. The trajectories do not change: a pruned
photo is a viewpoint flown through without a trigger (the heading still turns to it).

Array contracts: captures as planner.io.planfile.Capture (pos_enu (3,) metres ENU, yaw_rad,
gimbal_pitch_rad); samples as planner.recon.visibility.SampleSet.
"""

from __future__ import annotations

import heapq
import logging
import math
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
from scipy import sparse

from planner.arrays import BoolArray, FloatArray, IntArray
from planner.io.planfile import Capture
from planner.mission.group_floor import group_floor
from planner.mission.stereo_partners import restrict_to_stereo
from planner.params import ReconParams, SearchParams
from planner.recon.camera import Camera
from planner.recon.heuristic import h_prime_of, w_terms
from planner.recon.reconstructability import ReconState
from planner.recon.visibility import Visibility

log = logging.getLogger(__name__)

# pair terms evaluated at once when h is built: a memory bound, and the fastest measured (town,
# 9.05 M pairs: 2 M 0.74-0.80 s, 500 k 0.65-0.70 s, 100 k 0.83-0.88 s); any size gives the same
# bits (a point's pairs are all in one chunk, in the same order)
_PAIRS_PER_CHUNK = 500_000
#: threads computing the chunks' pair terms (a 2-core machine: the second core is idle here)
_H0_THREADS = 2
_EPS_H = 1e-9  # float slack of the h' comparison
_SPLIT_SEED = 20261224  # the fixed split of "coverage_split" (any seed: the halves are random)


@dataclass(frozen=True)
class PruneReport:
    """What the pass did: photos before / after, per vehicle (in plan order), why the rest
    stayed (refused because of h' or the coverage guard, or because of matching), and the
    share of the planner's samples at h' >= good_h before / after (h over every pair)."""

    n_before: int
    n_after: int
    per_vehicle_before: list[int]
    per_vehicle_after: list[int]
    refused_h: int
    refused_matching: int
    coverage_before: float
    coverage_after: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def keep_level_h(search: SearchParams, recon: ReconParams) -> float:
    """The h' level the pass keeps (see the module docstring)."""
    if search.prune_keep_h is not None:
        return float(search.prune_keep_h)
    if search.capture_gain_cap_h is not None:
        return float(search.capture_gain_cap_h)
    return float(recon.good_h)


class _Observations:
    """Every (point, photo) observation, sorted by point: the state of the pass.

    pt (N,), view (N,) int; u (N, 3) unit s -> v; d (N,) metres; cos_t (N,); ptr (n_points + 1,)
    CSR of the points; h0 (N,) the observation's share of h(s) (sum of w with the other alive
    observations of s); alive (N,) bool; h (n_points,) eq. 5 over the alive observations.
    """

    def __init__(self, captures: list[Capture], camera: Camera, visibility: Visibility,
                 params: ReconParams) -> None:
        self.params = params
        self.d_max_m = camera.d_max_m
        pts, views, us, ds, cs = [], [], [], [], []
        for k, c in enumerate(captures):
            pos = np.asarray(c.pos_enu, dtype=np.float64)
            vs = visibility.view_set(pos)
            if vs.size == 0:
                continue
            sel = np.flatnonzero(camera.in_fov(pos, c.yaw_rad, c.gimbal_pitch_rad,
                                               vs.offsets.astype(np.float64) + pos))
            d = vs.dist_m[sel].astype(np.float64)
            pts.append(vs.indices[sel])
            views.append(np.full(sel.size, k, dtype=np.int64))
            us.append(-vs.offsets[sel].astype(np.float64) / np.maximum(d, 1e-9)[:, None])
            ds.append(d)
            cs.append(vs.cos_incidence[sel].astype(np.float64))
        n_pts = visibility.n_samples
        if pts:
            pt, view = np.concatenate(pts), np.concatenate(views)
        else:
            pt = view = np.zeros(0, dtype=np.int64)
        order = np.lexsort((view, pt))
        self.pt, self.view = pt[order], view[order]
        self.u = np.concatenate(us)[order] if us else np.zeros((0, 3))
        self.d = np.concatenate(ds)[order] if ds else np.zeros(0)
        self.cos_t = np.concatenate(cs)[order] if cs else np.zeros(0)
        self.ptr = np.searchsorted(self.pt, np.arange(n_pts + 1))
        self.alive = np.ones(self.pt.size, dtype=bool)
        self.h0 = self._initial_h0()
        self.h: FloatArray = np.asarray(np.bincount(self.pt, weights=self.h0, minlength=n_pts)
                                        * 0.5, dtype=np.float64)
        # observations of each photo (positions in the sorted arrays)
        by_view = np.argsort(self.view, kind="stable")
        bounds = np.searchsorted(self.view[by_view], np.arange(len(captures) + 1))
        self.of_view: list[IntArray] = [by_view[bounds[k]:bounds[k + 1]]
                                        for k in range(len(captures))]

    def _w(self, a: IntArray, b: IntArray) -> FloatArray:
        """w (eq. 1-4) of the observation pairs (a[i], b[i]) (same point). np.take rather than
        fancy indexing: the same rows, gathered faster."""
        cos_a = np.einsum("ij,ij->i", np.take(self.u, a, axis=0), np.take(self.u, b, axis=0))
        return np.asarray(w_terms(cos_a, np.maximum(np.take(self.d, a), np.take(self.d, b)),
                                  np.minimum(np.take(self.cos_t, a), np.take(self.cos_t, b)),
                                  self.params, self.d_max_m), dtype=np.float64)

    def _initial_h0(self) -> FloatArray:
        """h0 of every observation: sum of w with every other observation of its point. The
        points go in chunks whose pairs fit in memory; a chunk's pair terms (large numpy
        operations, which release the GIL) are computed in ``_H0_THREADS`` threads, and added
        to h0 here in chunk order: a chunk's points are its own, so h0 gets the same bits."""
        h0 = np.zeros(self.pt.size)
        m = np.diff(self.ptr)
        pairs = m * (m - 1) // 2
        cum = np.cumsum(pairs)
        chunks: list[IntArray] = []
        start = 0
        while start < m.size:  # chunks of points whose pairs fit in memory
            base = cum[start - 1] if start else 0
            stop = int(np.searchsorted(cum, base + _PAIRS_PER_CHUNK, side="right"))
            stop = max(stop, start + 1)
            sel = np.arange(start, stop)
            sel = sel[m[sel] > 1]
            if sel.size:
                chunks.append(sel)
            start = stop

        def terms(sel: IntArray) -> tuple[IntArray, IntArray, FloatArray]:
            a, b = self._pairs_of(sel)
            return a, b, self._w(a, b)

        with ThreadPoolExecutor(_H0_THREADS, thread_name_prefix="prune-h0") as pool:
            for a, b, w in pool.map(terms, chunks):  # in chunk order
                np.add.at(h0, a, w)
                np.add.at(h0, b, w)
        return h0

    def _pairs_of(self, points: IntArray) -> tuple[IntArray, IntArray]:
        """All observation pairs (a < b) of the given points (each with >= 2 observations)."""
        aa, bb = [], []
        m = np.diff(self.ptr)[points]
        for mm in np.unique(m):
            grp = points[m == mm]
            ia, ib = np.triu_indices(int(mm), 1)
            base = self.ptr[grp][:, None]
            aa.append((base + ia[None, :]).ravel())
            bb.append((base + ib[None, :]).ravel())
        return np.concatenate(aa), np.concatenate(bb)

    def h_prime_loss(self, k: int) -> tuple[IntArray, FloatArray, FloatArray]:
        """(points, h before, h after) if photo k were removed now."""
        obs = self.of_view[k]
        obs = obs[self.alive[obs]]
        p = self.pt[obs]
        hb = np.asarray(self.h[p], dtype=np.float64)
        return p, hb, hb - np.asarray(self.h0[obs], dtype=np.float64)

    def remove(self, k: int) -> None:
        """Remove photo k: its observations die and their w terms leave the others' h0."""
        obs = self.of_view[k]
        obs = obs[self.alive[obs]]
        if obs.size == 0:
            return
        p = self.pt[obs]
        self.h[p] -= self.h0[obs]
        self.alive[obs] = False
        self.h0[obs] = 0.0
        lo, hi = self.ptr[p], self.ptr[p + 1]
        n = hi - lo
        own = np.repeat(obs, n)
        other = np.repeat(lo - np.cumsum(n) + n, n) + np.arange(int(n.sum()))
        ok = self.alive[other]
        own, other = own[ok], other[ok]
        if own.size:
            np.subtract.at(self.h0, other, self._w(own, other))


def _partners(obs: _Observations, n_views: int, min_overlap: float) -> sparse.csr_matrix:
    """(n_views, n_views) bool: match partners (see the module docstring)."""
    a = sparse.csr_matrix((np.ones(obs.pt.size, dtype=np.int32), (obs.view, obs.pt)),
                          shape=(n_views, int(obs.ptr.size - 1)))
    shared = (a @ a.T).tocoo()
    n_seen = np.asarray(a.sum(axis=1)).ravel()
    ok = ((shared.row != shared.col)
          & (shared.data >= min_overlap * n_seen[shared.row])
          & (shared.data >= min_overlap * n_seen[shared.col]))
    return sparse.csr_matrix((np.ones(int(ok.sum()), dtype=bool),
                              (shared.row[ok], shared.col[ok])), shape=(n_views, n_views))


def prune_captures(vehicles: list[list[Capture]], camera: Camera, visibility: Visibility,
                   recon: ReconParams, search: SearchParams,
                   min_coverage: float | None = None, labels: IntArray | None = None
                   ) -> tuple[list[list[Capture]], PruneReport]:
    """The photos of every vehicle (in time order) after the pass (see the module docstring),
    in the same order, and its report. visibility: the planner's samples (never held-out).
    min_coverage: the share of the planner's samples at h' >= good_h the pass keeps (None:
    ``recon.target_fraction``; an equal-coverage comparison passes another method's share on
    the same samples, planner.mission.equal_coverage). labels: (n_samples,) int, each sample's
    surface group (-1: none) for ``search.prune_group_floor`` (None: no group floors)."""
    flat = [c for caps in vehicles for c in caps]
    owner = np.repeat(np.arange(len(vehicles)), [len(c) for c in vehicles])
    n = len(flat)
    before = [len(c) for c in vehicles]
    if n == 0:
        return [list(c) for c in vehicles], PruneReport(0, 0, before, before, 0, 0, 0.0, 0.0)
    obs = _Observations(flat, camera, visibility, recon)
    keep_h = keep_level_h(search, recon)
    h_before = h_prime_of(obs.h, recon)
    split = search.prune_objective == "coverage_split"
    by_coverage = search.prune_objective in ("coverage", "coverage_split")
    # "coverage_split": the removals are chosen on one half of the planner's samples and the
    # guard counts the other half (module docstring); otherwise both are every sample
    choose, guard = _halves(h_before.size, split)
    floor = np.minimum(h_before, keep_h) - search.prune_slack_h - _EPS_H
    if search.prune_protect_h is not None:  # points below it may lose (module docstring)
        floor[h_before < search.prune_protect_h] = -np.inf
    if by_coverage:  # only the coverage guard below holds (module docstring, "Objectives")
        floor[:] = -np.inf
    part = restrict_to_stereo(_partners(obs, n, search.prune_min_overlap), flat, obs.view,
                              obs.d, search)
    n_part = np.asarray(part.sum(axis=1)).ravel().astype(np.int64)
    need = np.minimum(n_part, search.prune_min_partners)
    kept = np.ones(n, dtype=bool)
    # the coverage guard: the fraction of points at h' >= good_h never falls below the
    # planner's target (nor below its value before, when that is already short of it)
    covered = h_before >= recon.good_h
    n_cov = int(np.count_nonzero(covered & guard))
    target = recon.target_fraction if min_coverage is None else min_coverage
    min_cov = min(n_cov, math.ceil(target * int(np.count_nonzero(guard))))
    grp = group_floor(labels, covered, search.prune_group_floor)
    # "coverage": the photos that uncover the fewest points first, then the least h' lost
    weight_lost = recon.h_max * (covered.size + 1.0) if by_coverage else 0.0  # > any h' sum

    def score(k: int) -> float:
        p, hb, ha = obs.h_prime_loss(k)
        if split:
            on = choose[p]
            hb, ha = hb[on], ha[on]
        hpb, hpa = h_prime_of(hb, recon), h_prime_of(ha, recon)
        loss = float((hpb - hpa).sum())
        if by_coverage:
            loss += weight_lost * int(np.count_nonzero((hpb >= recon.good_h)
                                                       & (hpa < recon.good_h)))
        return loss

    heap = [(score(k), k) for k in range(n)]
    heapq.heapify(heap)
    refused_h = refused_m = 0
    while heap:
        s, k = heapq.heappop(heap)
        s_now = score(k)
        if heap and s_now > heap[0][0] + _EPS_H and s_now > s + _EPS_H:
            heapq.heappush(heap, (s_now, k))  # lazy greedy: no longer the least, re-queue
            continue
        p, hb, ha = obs.h_prime_loss(k)
        hpb, hpa = h_prime_of(hb, recon), h_prime_of(ha, recon)
        lost = int(np.count_nonzero((hpb >= recon.good_h) & (hpa < recon.good_h) & guard[p]))
        if grp is not None and not grp.allows(p, hpb, hpa, recon.good_h):
            refused_h += 1
            continue
        if np.any(hpa < floor[p]) or n_cov - lost < min_cov:
            refused_h += 1
            if split:  # the guard half reached its floor: the pass stops there
                refused_h += len(heap)
                break
            continue
        mates = part.indices[part.indptr[k]:part.indptr[k + 1]]
        mates = mates[kept[mates]]
        if np.any(n_part[mates] - 1 < need[mates]):
            refused_m += 1
            continue
        obs.remove(k)
        if grp is not None:
            grp.remove(p, hpb, hpa, recon.good_h)
        kept[k] = False
        n_cov -= lost
        n_part[mates] -= 1
    out: list[list[Capture]] = [[] for _ in vehicles]
    for i in np.flatnonzero(kept):
        out[int(owner[i])].append(flat[int(i)])
    frac = 1.0 / max(covered.size, 1)
    n_after = (int(np.count_nonzero(h_prime_of(obs.h, recon) >= recon.good_h))
               if split else n_cov)  # the guard counted half the samples: all of them here
    report = PruneReport(n, int(kept.sum()), before, [len(c) for c in out], refused_h, refused_m,
                         float(covered.sum() * frac), float(n_after * frac))
    log.info("capture pruning: %d -> %d photos (refused: %d for h', %d for matching)",
             n, report.n_after, refused_h, refused_m)
    return out, report


def guard_half(n_points: int) -> BoolArray:
    """(n_points,) bool: the fixed pseudo-random half of the planner's samples (n_points // 2 of
    them, ``_SPLIT_SEED``) that stops the "coverage_split" pass; the others choose."""
    guard = np.zeros(n_points, dtype=bool)
    guard[np.random.default_rng(_SPLIT_SEED).permutation(n_points)[: n_points // 2]] = True
    return guard


def _halves(n_points: int, split: bool) -> tuple[BoolArray, BoolArray]:
    """(choose, guard) (n_points,) bool: with ``split``, ``guard_half`` and the rest, else every
    point in both."""
    if not split:
        every = np.ones(n_points, dtype=bool)
        return every, every
    guard = guard_half(n_points)
    return ~guard, guard


def recon_of(vehicles: list[list[Capture]], prep: Any) -> ReconState:
    """A fresh ReconState of the planner's samples (``prep``: planner.mission.prep.Prepared)
    holding the given photos, in plan order: the planner's own coverage after the pass."""
    recon = ReconState(prep.samples, prep.camera, prep.visibility, prep.params.recon)
    for caps in vehicles:
        for c in caps:
            recon.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    return recon


__all__ = ["PruneReport", "guard_half", "keep_level_h", "prune_captures", "recon_of"]
