"""Reference twins of the fast paths of ``ReconState`` (issue 13, part 2: planning time).

``reference_query`` is ``ReconState.query`` as it was before the speed-up: the increase of h
(eq. 1-5) summed over *every* point the position sees, also those whose h' is already at the
cap of the marginal gain (where it adds exactly 0), and the GSD limit of the gain
(``ReconState.set_gain_gsd_limit``) applied point by point. The fast query skips those; the
tests compare the two on states with many commits.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.recon.heuristic import h_prime_of
from planner.recon.pair_weights import view_geometry
from planner.recon.reconstructability import ReconState


def reference_query(state: ReconState, pos: ArrayLike, cap_h: float | None = None
                    ) -> tuple[FloatArray, int]:
    """As ``state.query(pos, cap_h)``: c (k,) per direction of ``camera.directions()`` and the
    index of the best; the obvious version (every visible point's pair terms summed)."""
    vs = state.visibility.view_set(pos)
    if vs.size == 0:
        return np.zeros(state.camera.n_directions), 0
    idx, u, d, c = view_geometry(vs)
    dh = state._delta_h(idx, u, d, c)[0]
    if cap_h is None:
        score = state._terms(idx, dh).astype(np.float32)
    else:
        h = state.h[idx]
        score = (np.minimum(h_prime_of(h + dh, state.params), cap_h)
                 - np.minimum(h_prime_of(h, state.params), cap_h)
                 + state.params.k7 * (state.n_observations[idx] == 0)).astype(np.float32)
        if state.gain_gsd_limit_m is not None:  # the GSD limit, point by point
            for i in range(vs.size):
                if float(vs.dist_m[i]) > state.gain_gsd_limit_m * float(vs.cos_incidence[i]):
                    score[i] = 0.0
    fov = state.camera.in_fov_offsets_all(vs.offsets)
    out = (fov.astype(np.float32) @ score).astype(np.float64)
    return out, int(np.argmax(out))


__all__ = ["reference_query"]
