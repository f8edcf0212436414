"""Reconstructability heuristics (paper 3.1.1, eq. 1-8) and the contribution c (eq. 15).

For a surface point s with unit normal n, a view v_i is described at s by the unit vector
``u_i = (v_i - s) / |v_i - s|``, the distance ``d_i = |v_i - s|`` and ``cos theta_i = n . u_i``.
For a pair of views (eq. 1-4)::

    w(s, v_i, v_j) = w1(alpha) w2(alpha) w3(d_m) cos(theta_m)
    alpha = angle(u_i, u_j), d_m = max(d_i, d_j), theta_m = max(theta_i, theta_j)
    w1 = sigmoid(k1 (alpha - alpha1)), w2 = 1 - sigmoid(k2 (alpha - alpha2)),
    w3 = 1 - min(d_m / d_max, 1)

h (eq. 5) is the sum of w over the pairs of views that see s (delta = ``planner.recon.visibility``);
h' (eq. 6) = 2 h_max (0.5 - 1 / (1 + exp(k3 h))), computed as the identical, overflow-free
``h_max tanh(k3 h / 2)``.

Contribution of a view v (eq. 7-8), evaluated on the state *including* v: for each point s that v
sees, h0 = sum over the other views v_j seeing s of w(s, v, v_j) and the point adds
``h0 / h * h'(h)``. A point seen by v alone has h0 = h = 0: that 0/0 term is taken as 0 (the
point gained nothing reconstructable yet). Eq. 15: ``c = contribution + k7 * U`` where U counts
the "new" points v sees, i.e. points with no previous observation at all (seen by no view yet).

Incremental state (``ReconState``): each point keeps its observations (u, d, cos theta, view id)
in fixed-size padded arrays ``(n, max_obs)``. A new view v that sees s raises h(s) by
``sum_j w(s, v, v_j)`` over the stored observations j; this is computed vectorised over all the
points v sees, so a commit touches only those points and a query computes the same increment
(which does not depend on v's direction) once and then sums it per direction with one
(directions x points) field-of-view mask. Once a point holds ``max_obs_per_point`` observations
(64; uavmvs keeps 32) further views still add their pair terms with the stored ones to h, but are
not stored, so later views do not pair with them (``reference_h`` implements the same rule from
scratch, and the tests compare). The pure formulas (w, h', the eq. 7 terms, ``reference_h``) are
in ``planner.recon.heuristic``; the vectorised w of a new view against the stored observations
in ``planner.recon.pair_weights``.

The GSD limit of the gain (``set_gain_gsd_limit``, planner.recon.capture_gain): the marginal
gain (``marginal_gain``, ``query`` with ``cap_h``) can count only the points a view resolves at
the target GSD, ``d / cos theta <= limit`` (d_max is the distance of the target GSD on a surface
facing the camera; seen at incidence theta the surface's footprint per pixel grows by
1 / cos theta). h itself (``commit``, eq. 5) and eq. 15's c (``query`` without cap) are the
paper's, unchanged: the limit decides which photos are worth taking, not what they add.
"""

from __future__ import annotations

import copy as _copy
import itertools

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import BoolArray, Float32Array, FloatArray, Int32Array, IntArray
from planner.params import ReconParams
from planner.recon.camera import Camera, _position
from planner.recon.gain_memo import GainMemo
from planner.recon.heuristic import h_prime_of, point_contributions
from planner.recon.pair_weights import pair_delta_h, pair_weights, view_geometry
from planner.recon.stored_obs import StoredObservations, _read_only
from planner.recon.view_record import ViewTerms, _ViewRecord
from planner.recon.visibility import SampleSet, Visibility, VisibleSet

__all__ = ["ReconState", "StoredObservations", "ViewTerms"]


# every change of any ReconState (commit, rollback, copy) takes a new number: a memo keyed by
# it can never be read for another state
_VERSIONS = itertools.count(1)


class ReconState:
    """Incremental reconstructability of a sample set under a growing set of views.

    samples: points (n, 3), normals (n, 3); camera: the camera model; visibility: delta(s, v)
    for the same samples; params: ReconParams. See the module docstring for the math.
    """

    def __init__(
        self,
        samples: SampleSet,
        camera: Camera,
        visibility: Visibility,
        params: ReconParams | None = None,
    ) -> None:
        self.params = params if params is not None else ReconParams()
        self.camera = camera
        self.visibility = visibility
        self.n_points = visibility.n_samples
        if np.asarray(samples.points).shape[0] != self.n_points:
            raise ValueError("samples and visibility disagree on the number of points")
        self.d_max_m = camera.d_max_m
        n, m = self.n_points, self.params.max_obs_per_point
        self.max_obs = m
        self._h = np.zeros(n, dtype=np.float64)
        self._m = np.zeros(n, dtype=np.int32)  # stored observations
        self._seen = np.zeros(n, dtype=np.int32)  # all views that see the point
        self._obs_u = np.zeros((n, m, 3), dtype=np.float32)
        self._obs_d = np.zeros((n, m), dtype=np.float32)
        self._obs_cos = np.zeros((n, m), dtype=np.float32)
        self._obs_view = np.full((n, m), -1, dtype=np.int32)
        self._acc = np.zeros((n, m), dtype=np.float64)  # h0 of the view stored in each slot
        self._views: list[_ViewRecord] = []
        self._dir_yaw, self._dir_pitch = camera.directions()
        self._version = next(_VERSIONS)
        self._gain_memo = GainMemo()  # marginal_gain's, of one position (gain_memo)
        # the GSD limit of the marginal gain (metres; None: every visible point counts)
        self.gain_gsd_limit_m: float | None = None

    def set_gain_gsd_limit(self, limit_m: float | None) -> None:
        """Count, in the marginal gain only, the points with d / cos(incidence) <= limit_m
        (see the module docstring); None: every point the view sees (the default)."""
        if limit_m is not None and not limit_m > 0:
            raise ValueError(f"gain GSD limit must be > 0 m or None, got {limit_m!r}")
        self.gain_gsd_limit_m = None if limit_m is None else float(limit_m)
        self._version = next(_VERSIONS)

    def gain_resolved(self, vs: VisibleSet) -> BoolArray | None:
        """(n,) bool over ``vs``: the points within the gain's GSD limit; None: no limit."""
        lim = self.gain_gsd_limit_m
        if lim is None:
            return None
        return np.asarray(vs.dist_m.astype(np.float64)
                          <= lim * vs.cos_incidence.astype(np.float64))

    # ---------------------------------------------------------------- statistics
    @property
    def n_views(self) -> int:
        return len(self._views)

    @property
    def h(self) -> FloatArray:
        """(n,) additive heuristic h (eq. 5) per sample (a read-only view)."""
        return _read_only(self._h)

    @property
    def h_prime(self) -> FloatArray:
        """(n,) submodular heuristic h' (eq. 6) per sample."""
        return h_prime_of(self._h, self.params)

    @property
    def n_observations(self) -> Int32Array:
        """(n,) number of committed views that see each sample."""
        return self._seen.copy()

    def mean_h_prime(self) -> float:
        return float(self.h_prime.mean()) if self.n_points else 0.0

    def coverage_fraction(self) -> float:
        """Fraction of samples with h' >= good_h (12): the paper's termination measure."""
        if self.n_points == 0:
            return 0.0
        return float(np.count_nonzero(self.h_prime >= self.params.good_h) / self.n_points)

    def seen_fraction(self) -> float:
        """Fraction of samples seen by at least one committed view."""
        return float(np.count_nonzero(self._seen) / self.n_points) if self.n_points else 0.0

    def stats(self) -> dict[str, float]:
        """n_views, mean_h_prime, coverage_fraction, seen_fraction."""
        return {
            "n_views": float(self.n_views),
            "mean_h_prime": self.mean_h_prime(),
            "coverage_fraction": self.coverage_fraction(),
            "seen_fraction": self.seen_fraction(),
        }

    def stored_observations(self) -> StoredObservations:
        """Read-only views of h, the view counts and the stored observations (stored_obs)."""
        return StoredObservations.of(self._h, self._seen, self._m, self._obs_u, self._obs_d,
                                     self._obs_cos)

    def view(self, view_id: int) -> tuple[FloatArray, float, float]:
        """(pos_enu (3,), yaw_rad, pitch_rad) of a committed view."""
        r = self._views[view_id]
        return r.pos_enu.copy(), r.yaw_rad, r.pitch_rad

    def view_points(self, view_id: int) -> IntArray:
        """Sample indices a committed view sees."""
        return self._views[view_id].points.copy()

    # ---------------------------------------------------------------- core math
    def _delta_h(self, idx: IntArray, u: Float32Array, d: Float32Array, cos_t: Float32Array
                 ) -> tuple[FloatArray, Int32Array, IntArray, Float32Array]:
        """h increase at idx if a view with these per-point geometries were added.

        Returns (dh (p,), stored counts (p,), flat pair indices (T,), their w terms (T,))."""
        ms = np.minimum(self._m[idx], self.max_obs).astype(np.int32)
        _, lin, w = self._pair_w(idx, u, d, cos_t, ms)
        dh = np.zeros(idx.size, dtype=np.float64)
        nz = ms > 0
        if w.size:
            starts = (np.cumsum(ms) - ms)[nz]
            dh[nz] = np.add.reduceat(w.astype(np.float64), starts)
        return dh, ms, lin, w

    def _dh(self, idx: IntArray, u: Float32Array, d: Float32Array, cos_t: Float32Array
            ) -> FloatArray:
        """``_delta_h``'s dh alone, the same bits (``pair_delta_h``: no pair rows kept)."""
        ms = np.minimum(self._m[idx], self.max_obs).astype(np.int32)
        return pair_delta_h(self._obs_u, self._obs_d, self._obs_cos, idx, u, d, cos_t, ms,
                            self.params, self.d_max_m)

    def _pair_w(self, idx: IntArray, u: Float32Array, d: Float32Array, cos_t: Float32Array,
                n_slots: Int32Array) -> tuple[IntArray, IntArray, Float32Array]:
        """``pair_weights`` against this state's stored observations."""
        return pair_weights(self._obs_u, self._obs_d, self._obs_cos, idx, u, d, cos_t, n_slots,
                            self.params, self.d_max_m)

    def _terms(self, idx: IntArray, dh: FloatArray) -> FloatArray:
        """Per-point c terms: eq. 7 share on the new state + k7 * (point new)."""
        a = point_contributions(dh, self._h[idx] + dh, self.params)
        return a + self.params.k7 * (self._seen[idx] == 0)

    def _fov(self, vs: VisibleSet, yaw_rad: float, pitch_rad: float) -> BoolArray:
        return self.camera.in_fov(
            vs.pos_enu, yaw_rad, pitch_rad, vs.offsets.astype(np.float64) + vs.pos_enu
        )

    # ---------------------------------------------------------------- queries
    def query(self, pos: ArrayLike, cap_h: float | None = None) -> tuple[FloatArray, int]:
        """c (eq. 15) of a view at pos (3,) for every direction of ``camera.directions()``;
        with ``cap_h``, the marginal gain instead (as ``marginal_gain``, per direction).

        Returns (c (k,), index of the best direction). Nothing is committed.
        """
        vs = self.visibility.view_set(pos)
        if vs.size == 0:
            return np.zeros(self.camera.n_directions), 0
        if cap_h is None:
            idx, u, d, c = view_geometry(vs)
            dh = self._dh(idx, u, d, c)
            score = self._terms(idx, dh).astype(np.float32)
        else:
            # a point already at cap_h gains exactly 0 whatever dh is (h' rises with h), so
            # the pair terms of eq. 1-4 are summed only for the points below it: late in a
            # plan most points a candidate sees are there (``reference_query`` sums them all)
            idx = vs.indices
            h = self._h[idx]
            hp = h_prime_of(h, self.params)
            res = self.gain_resolved(vs)  # the GSD limit: points beyond it gain nothing
            below = np.flatnonzero(hp < cap_h if res is None else (hp < cap_h) & res)
            dh = np.zeros(idx.size, dtype=np.float64)
            if below.size:
                bi, u, d, c = view_geometry(vs, below)
                dh[below] = self._dh(bi, u, d, c)
            new = self._seen[idx] == 0
            score = (np.minimum(h_prime_of(h + dh, self.params), cap_h)
                     - np.minimum(hp, cap_h)
                     + self.params.k7 * (new if res is None else new & res)).astype(np.float32)
            # only points that gain anything need the field-of-view test (rounding of the sum
            # aside, the same c: ``reference_query``)
            nz = np.flatnonzero(score)
            if nz.size < idx.size:
                fov_nz = self.camera.in_fov_offsets_all(np.take(vs.offsets, nz, axis=0))
                out = (fov_nz.astype(np.float32) @ score[nz]).astype(np.float64)
                return out, int(np.argmax(out))
        fov = self.camera.in_fov_offsets_all(vs.offsets)
        out = (fov.astype(np.float32) @ score).astype(np.float64)
        return out, int(np.argmax(out))

    def view_terms(self, pos: ArrayLike) -> ViewTerms:
        """The per-point terms behind ``query`` (see ``ViewTerms``); nothing is committed."""
        vs = self.visibility.view_set(pos)
        idx, u, d, c = view_geometry(vs)
        dh = self._delta_h(idx, u, d, c)[0]
        fov = (self.camera.in_fov_offsets_all(vs.offsets) if vs.size
               else np.zeros((self.camera.n_directions, 0), dtype=bool))
        return ViewTerms(idx, dh, self._h[idx].copy(), self._seen[idx] == 0, fov)

    def best_direction(self, pos: ArrayLike) -> tuple[float, float, float]:
        """(c, yaw_rad, pitch_rad) of the best direction of the set at pos."""
        c, b = self.query(pos)
        return float(c[b]), float(self._dir_yaw[b]), float(self._dir_pitch[b])

    def contribution(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float) -> float:
        """c (eq. 15) of one view (pos (3,), any direction), not committed."""
        vs = self.visibility.view_set(pos)
        if vs.size == 0:
            return 0.0
        sel = np.flatnonzero(self._fov(vs, yaw_rad, pitch_rad))
        idx, u, d, c = view_geometry(vs, sel)
        dh = self._delta_h(idx, u, d, c)[0]
        return float(self._terms(idx, dh).sum())

    def marginal_gain(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float,
                      cap_h: float) -> float:
        """The submodular gain of one view (pos (3,), yaw, pitch), not committed: the rise of
        sum over its points of min(h', cap_h) if it were committed, plus k7 per point no view has
        seen yet (eq. 15's U: a first view adds no pair yet). A view over points already at
        cap_h gains nothing (planner.recon.capture_gain). Only the points within the GSD limit
        (``set_gain_gsd_limit``) count."""
        vs = self.visibility.view_set(pos)
        if vs.size == 0:
            return 0.0
        ok = self._fov(vs, yaw_rad, pitch_rad)
        res = self.gain_resolved(vs)
        sel = np.flatnonzero(ok if res is None else ok & res)
        if sel.size == 0:
            return 0.0
        idx = vs.indices[sel]
        h = self._h[idx]
        below = h_prime_of(h, self.params) < cap_h
        n_new = int(np.count_nonzero(self._seen[idx] == 0))
        if not below.any():
            return float(self.params.k7 * n_new)
        b = np.flatnonzero(below)
        dh = self._memo_delta_h(vs, sel[b])
        hb = h[b]
        gain = (np.minimum(h_prime_of(hb + dh, self.params), cap_h)
                - h_prime_of(hb, self.params)).sum()
        return float(gain + self.params.k7 * n_new)

    def _memo_delta_h(self, vs: VisibleSet, rows: IntArray) -> FloatArray:
        """``_delta_h`` of the points ``vs.indices[rows]`` for a view at vs.pos_enu, remembered
        for the last position until the state changes (planner.recon.gain_memo)."""

        def compute(miss: IntArray) -> FloatArray:
            i, u, d, c = view_geometry(vs, miss)
            return self._dh(i, u, d, c)

        return self._gain_memo.delta_h(self._version, vs, rows, compute)

    def view_contribution(self, view_id: int) -> float:
        """c (eq. 15) of a committed view on the current state: eq. 7 with h0 over all the
        other views that see each point (later ones included) plus k7 * the new points it saw
        when it was committed (U is a property of the view, fixed at commit)."""
        r = self._views[view_id]
        if r.points.size == 0:
            return self.params.k7 * r.n_new
        stored = r.slots >= 0
        # an unstored view never pairs with later views: its h0 stays what it added
        h0 = r.dh.copy()
        h0[stored] = self._acc[r.points[stored], r.slots[stored]]
        a = point_contributions(h0, self._h[r.points], self.params)
        return float(a.sum() + self.params.k7 * r.n_new)

    # ---------------------------------------------------------------- commit / undo
    def commit(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float) -> int:
        """Add a view; update only the samples it sees. Returns the view id (0, 1, ...)."""
        p = _position(pos)
        vs = self.visibility.view_set(p)
        self._version = next(_VERSIONS)
        view_id = len(self._views)
        sel = np.flatnonzero(self._fov(vs, yaw_rad, pitch_rad)) if vs.size else None
        if sel is None:
            sel = np.zeros(0, dtype=np.int64)
        idx, u, d, c = view_geometry(vs, sel)
        dh, ms, lin, w = self._delta_h(idx, u, d, c)
        h_before = self._h[idx].copy()
        n_new = int(np.count_nonzero(self._seen[idx] == 0))
        slots = np.where(ms < self.max_obs, ms, -1).astype(np.int32)
        # the earlier views' h0 (acc[lin] += w), h, this view's observation in each free slot,
        # the counts: compiled (planner.recon.compiled_commit, the same bits as its numpy twin)
        state = (self._acc, self._h, self._obs_u, self._obs_d, self._obs_cos, self._obs_view,
                 self._m, self._seen)
        from planner.recon.compiled_commit import (  # numba: imported on first use
            reference_store_commit,
            state_ready,
            store_commit,
        )

        store = store_commit if state_ready(*state) else reference_store_commit
        store(*state, lin, w, idx, dh, slots, u, d, c, view_id)
        self._views.append(
            _ViewRecord(p.copy(), float(yaw_rad), float(pitch_rad), idx, slots, ms, u, d, c,
                        h_before, dh, n_new)
        )
        return view_id

    def commit_direction(self, pos: ArrayLike, direction_index: int) -> int:
        """Commit a view at pos looking along direction ``direction_index`` of the set."""
        return self.commit(
            pos, float(self._dir_yaw[direction_index]), float(self._dir_pitch[direction_index])
        )

    def rollback(self, n_views: int) -> None:
        """Undo the most recent commits until ``n_views`` remain (cheaper than ``copy``)."""
        if not 0 <= n_views <= len(self._views):
            raise ValueError(f"cannot roll back to {n_views} views (have {len(self._views)})")
        self._version = next(_VERSIONS)
        while len(self._views) > n_views:
            r = self._views.pop()
            idx = r.points
            # the same inputs as at commit time, so the same w terms: take them off the
            # earlier views' h0
            _, lin, w = self._pair_w(idx, r.u, r.d, r.cos_t, r.n_paired)
            acc = self._acc.reshape(-1)
            acc[lin] -= w
            self._h[idx] = r.h_before
            stored = r.slots >= 0
            si = idx[stored]
            self._m[si] -= 1
            self._obs_view[si, r.slots[stored]] = -1
            self._acc[si, r.slots[stored]] = 0.0
            self._seen[idx] -= 1

    def copy(self) -> ReconState:
        """An independent copy (arrays copied; camera and visibility shared)."""
        new = _copy.copy(self)
        for name in ("_h", "_m", "_seen", "_obs_u", "_obs_d", "_obs_cos", "_obs_view", "_acc"):
            setattr(new, name, getattr(self, name).copy())
        new._views = list(self._views)
        new._version = next(_VERSIONS)
        new._gain_memo = GainMemo()
        return new
