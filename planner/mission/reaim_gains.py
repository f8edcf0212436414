"""Marginal gains of the re-aiming candidates, per position and incrementally (issue 13, part 2;
the selection is planner.mission.reaim_captures).

The candidates come in groups: one position on a flown trajectory (a time), its heading, and
K gimbal pitches. On a ``ReconState`` the gain of pitch k of the group at position x is (the
capture-gain rule, ``ReconState.marginal_gain``, its reference twin, tested equal)::

    sum over s in fov_k of  min(h'(h_s + dh_s), cap) - min(h'(h_s), cap)  +  k7 [s seen by none]

with dh_s the sum of the pair terms w(s, x, v_j) (eq. 1-4) over the observations j stored for
s. dh_s depends on x, not on the pitch, so it is computed once per group for its K pitches;
and it is *kept* between evaluations: the selection only commits (no rollback), so a point's
stored observations only grow, slot by slot (``ReconState`` appends them), and a later
evaluation adds the pair terms of the slots stored since the last one (``_done``) instead of
all of them. A point at h' >= cap that some view has seen gains nothing from any further view
(h only rises), so it leaves the group's live rows for good. The state is read through its
public, read-only ``ReconState.stored_observations`` (planner.recon.stored_obs). The
field-of-view mask of every pitch is computed once, on the first evaluation, with the test of
``Camera.in_fov`` on the same offsets. No GSD limit (``ReconState.set_gain_gsd_limit``): the
re-aiming's state has none.

Array contracts: a group's position (3,) metres ENU, heading radians clockwise from north,
pitches (K,) radians (negative down); gains (K,) float64.
"""

from __future__ import annotations

import numpy as np

from planner.arrays import BoolArray, FloatArray, Int32Array, IntArray
from planner.recon.camera import Camera, bool_fov, camera_basis
from planner.recon.heuristic import h_prime_of
from planner.recon.pair_weights import pair_weights, view_geometry
from planner.recon.reconstructability import ReconState
from planner.recon.stored_obs import StoredObservations
from planner.recon.visibility import VisibleSet


def group_bases(yaws_rad: FloatArray, pitches_rad: FloatArray
                ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Forward, right and up unit vectors (each (G, K, 3), ENU) of G groups' headings
    (yaws_rad (G,)) at K pitches (pitches_rad (K,)): ``camera_basis`` in one call."""
    g, k = yaws_rad.size, pitches_rad.size
    fwd, right, up = camera_basis(np.repeat(yaws_rad, k), np.tile(pitches_rad, g))
    return fwd.reshape(g, k, 3), right.reshape(g, k, 3), up.reshape(g, k, 3)


def fov_masks(camera: Camera, vs: VisibleSet,
              basis: tuple[FloatArray, FloatArray, FloatArray]) -> BoolArray:
    """(K, n) bool: which of the points of ``vs`` each pitch's image holds; basis: forward,
    right, up (each (K, 3)) of the group's pitches (``group_bases``); the test of
    ``Camera.in_fov`` on the offsets ``ReconState`` commits with."""
    pos = vs.pos_enu
    d = (vs.offsets.astype(np.float64) + pos) - pos
    fwd, right, up = basis

    def dot(v: FloatArray) -> FloatArray:
        return np.asarray(d[None, :, 0] * v[:, 0, None] + d[None, :, 1] * v[:, 1, None]
                          + d[None, :, 2] * v[:, 2, None])

    return bool_fov(dot(fwd), dot(right), dot(up), camera.tan_half_h, camera.tan_half_v)


class GroupGains:
    """The gains of one candidate group on one growing ``ReconState`` (module docstring).

    vs: the position's visible set (``Visibility.view_set``); fov: (K, n) bool over its rows
    (``fov_masks``); cap_h: the gain's cap on h'. The arrays are kept over the live rows only.
    """

    def __init__(self, vs: VisibleSet, fov: BoolArray, cap_h: float) -> None:
        self.vs = vs
        self.cap_h = float(cap_h)
        self.n_pitches = int(fov.shape[0])
        rows = np.flatnonzero(fov.any(axis=0))  # rows some pitch sees
        self._rows: IntArray = rows
        self._fov = np.ascontiguousarray(fov[:, rows])
        self._dh = np.zeros(rows.size, dtype=np.float64)
        self._done = np.zeros(rows.size, dtype=np.int32)  # stored slots summed into _dh

    def n_seen(self) -> IntArray:
        """(K,) the number of points each pitch sees now (its rows still live)."""
        return np.asarray(np.count_nonzero(self._fov, axis=1), dtype=np.int64)

    def gains(self, state: ReconState) -> FloatArray:
        """(K,) the gain of each pitch on ``state`` now (nothing is committed)."""
        params = state.params
        obs = state.stored_observations()
        idx = self.vs.indices[self._rows]
        h = obs.h[idx]
        hp = h_prime_of(h, params)
        new = obs.n_seen[idx] == 0
        keep = (hp < self.cap_h) | new
        if not keep.all():  # at the cap and seen: nothing to gain from now on
            self._rows, self._fov = self._rows[keep], np.ascontiguousarray(self._fov[:, keep])
            self._dh, self._done = self._dh[keep], self._done[keep]
            idx, h, hp, new = idx[keep], h[keep], hp[keep], new[keep]
        if idx.size == 0:
            return np.zeros(self.n_pitches)
        m = np.minimum(obs.n_stored[idx], state.max_obs).astype(np.int32)
        stale = np.flatnonzero(m > self._done)
        if stale.size:
            self._add_pairs(state, obs, stale, m[stale])
        term = (np.minimum(h_prime_of(h + self._dh, params), self.cap_h)
                - np.minimum(hp, self.cap_h) + params.k7 * new)
        return np.asarray(np.where(self._fov, term[None, :], 0.0).sum(axis=1),
                          dtype=np.float64)

    def _add_pairs(self, state: ReconState, obs: StoredObservations, live: IntArray,
                   m: Int32Array) -> None:
        """Add to dh the pair terms of the slots stored since the last evaluation (obs: the
        state's ``stored_observations``; live: the positions in the live rows; m: their stored
        counts now)."""
        first = self._done[live]
        count = (m - first).astype(np.int32)
        idx, u, d, c = view_geometry(self.vs, self._rows[live])
        mo = state.max_obs
        # pair_weights reads slots 0 .. count-1 of its rows: on the store seen as one slot per
        # row (n * max_obs, 1), row idx * max_obs + first is slot ``first`` of point idx
        flat_row = idx.astype(np.int64) * mo + first
        n_flat = obs.obs_d.size
        pr, _, w = pair_weights(obs.obs_u.reshape(n_flat, 1, 3), obs.obs_d.reshape(n_flat, 1),
                                obs.obs_cos.reshape(n_flat, 1), flat_row, u, d, c, count,
                                state.params, state.d_max_m)
        self._dh[live] += np.bincount(pr, weights=w.astype(np.float64), minlength=live.size)
        self._done[live] = m


__all__ = ["GroupGains", "fov_masks", "group_bases"]
