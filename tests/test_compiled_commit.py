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
from recon_helpers import wall_scene

import planner.recon.compiled_commit as compiled_commit
from planner.params import ReconParams
from planner.recon import (
    Camera,
    ReconState,
    Visibility,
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


def _state_bytes(r: ReconState) -> bytes:
    return b"".join(getattr(r, n).tobytes() for n in (
        "_h", "_m", "_seen", "_obs_u", "_obs_d", "_obs_cos", "_obs_view", "_acc"))


def test_a_state_grown_with_either_form_is_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    mesh, samples = wall_scene()
    camera = Camera()
    rng = np.random.default_rng(7)
    views = [(np.array([rng.uniform(0, 40), rng.uniform(0, 40), rng.uniform(12, 25)]),
              float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-1.2, 0.0)))
             for _ in range(40)]
    out = []
    for form in (store_commit, reference_store_commit):
        monkeypatch.setattr(compiled_commit, "store_commit", form)
        params = ReconParams(max_obs_per_point=6)  # slots fill up: the storage rule is used
        state = ReconState(samples, camera, Visibility(mesh, samples, camera), params)
        queries = []
        for pos, yaw, pitch in views:
            queries.append(state.query(pos, 14.0)[0].tobytes())
            state.commit(pos, yaw, pitch)
        state.rollback(30)
        out.append((_state_bytes(state), queries))
        assert np.count_nonzero(state.h) > 0 and int(state.n_observations.max()) > 6
    assert out[0][0] == out[1][0]
    assert out[0][1] == out[1][1]
