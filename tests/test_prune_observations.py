"""The pruning pass's observation state (planner.mission.prune_captures._Observations): its h0
and h are the same bytes whatever the chunk of pairs evaluated at once, and with the pair terms
gathered by fancy indexing (the former form) instead of np.take; the pass keeps the same photos
either way (random photo sets on the box scene, hypothesis)."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import prepared_box, random_photos

import planner.mission.prune_captures as prune
from planner.io import Capture
from planner.recon import w_terms


def _prep() -> Any:
    return prepared_box()


def _photos(prep: Any, seed: int, n: int) -> list[list[Capture]]:
    return random_photos(prep, seed, n)


def _fancy_w(self: Any, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The former ``_Observations._w`` (fancy indexing)."""
    cos_a = np.einsum("ij,ij->i", self.u[a], self.u[b])
    return np.asarray(w_terms(cos_a, np.maximum(self.d[a], self.d[b]),
                              np.minimum(self.cos_t[a], self.cos_t[b]), self.params,
                              self.d_max_m), dtype=np.float64)


@settings(max_examples=8, deadline=None)
@given(seed=st.integers(0, 2**16), n=st.integers(4, 40))
def test_h0_and_the_kept_photos_do_not_depend_on_the_chunk_or_the_gather(
        seed: int, n: int) -> None:
    prep = _prep()
    vehicles = _photos(prep, seed, n)
    flat = [c for caps in vehicles for c in caps]
    sp = prep.params.search
    results = []
    for chunk, fancy in ((2_000_000, True), (2_000_000, False), (500_000, False), (1, False),
                         (37, False), (10**9, True)):
        with pytest.MonkeyPatch.context() as mp:
            mp.setattr(prune, "_PAIRS_PER_CHUNK", chunk)
            if fancy:
                mp.setattr(prune._Observations, "_w", _fancy_w)
            obs = prune._Observations(flat, prep.camera, prep.visibility, prep.params.recon)
            kept, report = prune.prune_captures(vehicles, prep.camera, prep.visibility,
                                                prep.params.recon, sp)
        results.append((obs.h0.tobytes(), obs.h.tobytes(),
                        [[c.t_s for c in caps] for caps in kept], report.n_after))
    assert all(r == results[0] for r in results[1:])
    assert np.frombuffer(results[0][0]).any()  # pairs were formed
