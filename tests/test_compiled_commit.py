"""``planner.recon.compiled_commit.store_commit`` (a commit's stores into the ReconState,
compiled) against its numpy twin ``reference_store_commit``, byte for byte: on random states and
views (hypothesis: points with and without a free slot, no pairs, float32 w widened into the
float64 h0), and a ReconState grown, queried and rolled back with either form; a state array
that is not writeable takes the numpy form."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import grown_state

import planner.recon.compiled_commit as compiled_commit
from planner.recon import (
    reference_store_commit,
    state_ready,
    store_commit,
)


def _case(seed: int, n: int, m: int, p: int) -> tuple[list[np.ndarray], list[object]]:
    """A random state (n points, m slots) and a view over p of its points."""
    rng = np.random.default_rng(seed)
    count = rng.integers(0, m + 1, n).astype(np.int32)
    state = [rng.normal(size=(n, m)), rng.normal(size=n),
             rng.normal(size=(n, m, 3)).astype(np.float32),
             rng.uniform(1, 40, (n, m)).astype(np.float32),
             rng.uniform(0, 1, (n, m)).astype(np.float32),
             rng.integers(-1, 50, (n, m)).astype(np.int32), count,
             (count + rng.integers(0, 3, n)).astype(np.int32)]
    idx = np.sort(rng.choice(n, size=p, replace=False)).astype(np.int64)
    ms = count[idx]
    slots = np.where(ms < m, ms, -1).astype(np.int32)
    # the pairs: each stored slot of each seen point once (lin unique), as pair_weights gives
    lin = np.concatenate([i * m + np.arange(k) for i, k in zip(idx, ms, strict=True)]
                         + [np.zeros(0, dtype=np.int64)]).astype(np.int64)
    w = rng.normal(size=lin.size).astype(np.float32)
    view = [lin, w, idx, rng.normal(size=p) * 3, slots,
            rng.normal(size=(p, 3)).astype(np.float32),
            rng.uniform(1, 40, p).astype(np.float32), rng.uniform(0, 1, p).astype(np.float32),
            int(rng.integers(0, 1000))]
    return state, view


@settings(max_examples=150, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 30), m=st.integers(1, 6),
       frac=st.floats(0.0, 1.0))
def test_the_compiled_stores_are_the_numpy_ones_byte_for_byte(seed: int, n: int, m: int,
                                                              frac: float) -> None:
    state, view = _case(seed, n, m, round(frac * n))
    a = [x.copy() for x in state]
    b = [x.copy() for x in state]
    store_commit(*a, *view)  # type: ignore[arg-type]
    reference_store_commit(*b, *view)  # type: ignore[arg-type]
    assert [x.tobytes() for x in a] == [x.tobytes() for x in b]


def test_the_cases_change_the_state() -> None:
    """The random cases store observations and pair terms (the test above compares writes)."""
    state, view = _case(3, 30, 4, 20)
    before = [x.copy() for x in state]
    store_commit(*state, *view)  # type: ignore[arg-type]
    assert all(x.tobytes() != y.tobytes() for x, y in zip(state, before, strict=True))


def test_a_state_that_is_not_writeable_takes_the_numpy_form() -> None:
    state, _ = _case(1, 5, 2, 3)
    assert state_ready(*state)
    state[1].flags.writeable = False
    assert not state_ready(*state)


def test_a_state_grown_with_either_form_is_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    out = []
    for form in (store_commit, reference_store_commit):
        monkeypatch.setattr(compiled_commit, "store_commit", form)
        out.append(grown_state(7, 14.0))
    assert out[0] == out[1]
