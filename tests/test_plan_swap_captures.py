"""Exchanges after the split pruning (issue 13, part 2; planner.mission.swap_captures).

- For any random set of photos on a box scene and any target (property test), the pass only
  keeps photos of its pool, never more than it was given, never lowers the choose half's count
  at h' >= good_h nor takes the guard half below min(target, its share before) (both
  recomputed from scratch, pair by pair), keeps every photo's match partners, and is
  deterministic;
- its state (h after photos taken out and put back) equals h from scratch (the reference);
- on one of the first random sets it finds an exchange and ends with fewer photos;
- the matching rule's partner counts follow every photo out and back in, removed ones too.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import h_prime_from_scratch, overlap_partners, prepared_box, random_photos

from planner.io import Capture
from planner.mission import guard_half
from planner.mission.prune_captures import prune_captures
from planner.mission.swap_captures import _SwapState, swap_captures
from planner.recon import h_prime_of

N_VIEWS = 32
def _prep() -> Any:
    return prepared_box()


def _photos(prep: Any, seed: int) -> list[list[Capture]]:
    return random_photos(prep, seed, N_VIEWS)


def _h_prime(prep: Any, caps: list[Capture], rp: Any) -> np.ndarray:
    return h_prime_from_scratch(prep, caps, rp)


def _partners(prep: Any, caps: list[Capture], min_overlap: float) -> np.ndarray:
    return overlap_partners(prep, caps, min_overlap)


def _setting(prep: Any, seed: int, target: float, margin: float
             ) -> tuple[Any, Any, list[list[Capture]], list[list[Capture]]]:
    """(recon params, search params, pool, the split pass's photos at target + margin): good_h
    at the 40th percentile of the pool's h' (random photos bring few points to 12)."""
    pool = _photos(prep, seed)
    before = _h_prime(prep, [c for v in pool for c in v], prep.params.recon)
    rp = prep.params.recon.model_copy(update={"good_h": float(np.quantile(before, 0.4)),
                                              "target_fraction": target})
    sp = prep.params.search.model_copy(update={"prune_objective": "coverage_split"})
    kept, _ = prune_captures(pool, prep.camera, prep.visibility, rp, sp,
                             min(target + margin, 1.0))
    return rp, sp, pool, kept


@settings(max_examples=4, deadline=None)
@given(seed=st.integers(0, 2**16), target=st.floats(0.2, 0.6), margin=st.floats(0.0, 0.1))
def test_the_exchanges_never_add_photos_nor_lower_either_half(seed: int, target: float,
                                                              margin: float) -> None:
    prep = _prep()
    rp, sp, pool, kept = _setting(prep, seed, target, margin)
    out, rep = swap_captures(kept, pool, prep.camera, prep.visibility, rp, sp, target)
    flat_in, flat_out = [c for v in kept for c in v], [c for v in out for c in v]
    ids = {id(c) for v in pool for c in v}
    assert all(id(c) in ids for c in flat_out)  # photos of the pool, unchanged
    for v_pool, v_out in zip(pool, out, strict=True):  # each vehicle's own, in time order
        assert {id(c) for c in v_out} <= {id(c) for c in v_pool}
        assert [c.t_s for c in v_out] == sorted(c.t_s for c in v_out)
    assert rep.n_before == len(flat_in) and rep.n_after == len(flat_out)
    assert rep.n_after <= rep.n_before - rep.exchanges  # each exchange: at least one fewer
    before, after = _h_prime(prep, flat_in, rp), _h_prime(prep, flat_out, rp)
    g = guard_half(before.size)
    good = rp.good_h - 1e-9
    assert np.mean(after[g] >= good) >= min(np.mean(before[g] >= good), target) - 1e-9
    assert np.count_nonzero(after[~g] >= good) >= np.count_nonzero(before[~g] >= good)
    p_in = _partners(prep, flat_in, sp.prune_min_overlap)
    p_out = _partners(prep, flat_out, sp.prune_min_overlap)
    still = [i for i, c in enumerate(flat_in) if id(c) in {id(k) for k in flat_out}]
    kept_out = [i for i, c in enumerate(flat_out) if id(c) in {id(k) for k in flat_in}]
    assert np.all(p_out[kept_out] >= np.minimum(p_in[still], sp.prune_min_partners))
    again, rep2 = swap_captures(kept, pool, prep.camera, prep.visibility, rp, sp, target)
    assert [[id(c) for c in v] for v in again] == [[id(c) for c in v] for v in out]
    assert rep2.n_after == rep.n_after and rep2.exchanges == rep.exchanges


def test_the_state_after_photos_out_and_back_in_is_h_from_scratch() -> None:
    prep = _prep()
    pool = [c for v in _photos(prep, 5) for c in v]
    rng = np.random.default_rng(3)
    kept = rng.random(len(pool)) < 0.6
    st_ = _SwapState(pool, prep.camera, prep.visibility, prep.params.recon, kept)
    for k in rng.choice(len(pool), 25):
        st_.toggle(int(k))
    # the incremental state against one built with the same photos kept (the same float32
    # geometry of the view sets: only the order of the float64 sums differs) ...
    fresh = _SwapState(pool, prep.camera, prep.visibility, prep.params.recon, st_.kept.copy())
    np.testing.assert_allclose(st_.h, fresh.h, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(st_.g, fresh.g, rtol=1e-12, atol=1e-12)
    # ... and against eq. 5 from scratch on the float64 sample positions: the view sets store
    # offsets, distances and incidences as float32 (planner.recon.visibility), ~1e-7 relative
    ref = _h_prime(prep, [c for c, on in zip(pool, st_.kept, strict=True) if on],
                   prep.params.recon)
    np.testing.assert_allclose(h_prime_of(st_.h, prep.params.recon), ref, rtol=1e-5,
                               atol=1e-6)


def test_a_photo_that_replaces_two_is_exchanged() -> None:
    """On one of the first random sets the greedy split pass leaves an exchange (one removed
    photo back for two kept ones): the pass finds it and ends with fewer photos."""
    prep = _prep()
    best = None
    for seed in range(40):  # the first random set on which an exchange exists
        rp, sp, pool, kept = _setting(prep, seed, 0.4, 0.05)
        out, rep = swap_captures(kept, pool, prep.camera, prep.visibility, rp, sp, 0.4)
        if rep.exchanges:
            best = (rp, kept, out, rep)
            break
    assert best is not None, "no random set with an exchange"
    rp, kept, out, rep = best
    assert rep.n_after < rep.n_before and sum(map(len, out)) < sum(map(len, kept))
    assert rep.guard_after >= min(rep.guard_before, rp.target_fraction) - 1e-9


@settings(max_examples=30, deadline=None)
@given(n=st.integers(2, 12), seed=st.integers(0, 2**16), steps=st.integers(1, 30))
def test_partner_counts_follow_every_toggle_of_kept_and_removed_photos(n: int, seed: int,
                                                                        steps: int) -> None:
    """The matching rule's counts (each photo's partners among the kept ones) equal the count
    from scratch after any sequence of photos out and back in, for removed photos too (a
    removed photo's count is read again when the exchange puts it back)."""
    from scipy import sparse

    from planner.mission.swap_captures import _PartnerCounts

    rng = np.random.default_rng(seed)
    upper = np.triu(rng.random((n, n)) < 0.5, 1)
    dense = upper | upper.T
    kept = rng.random(n) < 0.6
    counts = _PartnerCounts(sparse.csr_matrix(dense), kept)
    for k in rng.integers(0, n, steps):
        counts.toggle(int(k), bool(kept[k]))
        kept[k] = not kept[k]
        np.testing.assert_array_equal(counts.n, dense[:, kept].sum(axis=1))
        for j in range(n):
            mates = sorted(counts.mates(j, kept).tolist())
            assert mates == np.flatnonzero(dense[j] & kept).tolist()
