"""The compiled pair weights (planner.recon.compiled_pairs, used by ``pair_weights``) against
the numpy form ``reference_pair_weights``, byte for byte: random float32 stores of unit vectors,
distances and cosines (some near the clip bounds, some past d_max, NaN entries), random views,
points with 0 .. max_obs slots read (empty views and views reading no slot among them), int32
and int64 point indices; a read-only store takes the numpy form; and a ReconState grown with
either form holds the same bytes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import grown_state

import planner.recon.reconstructability as reconstructability
from planner.params import ReconParams
from planner.recon import pair_delta_h, reference_pair_delta_h, reference_pair_weights, slot_sums
from planner.recon.pair_weights import pair_weights


def _unit(rng: np.random.Generator, n: int) -> np.ndarray:
    v = rng.normal(size=(n, 3))
    return (v / np.linalg.norm(v, axis=1, keepdims=True)).astype(np.float32)


def _case(seed: int, n_points: int, max_obs: int, n_view: int, idx_dtype: type
          ) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    obs_u = _unit(rng, n_points * max_obs).reshape(n_points, max_obs, 3)
    obs_d = rng.uniform(0.5, 60.0, size=(n_points, max_obs)).astype(np.float32)
    obs_cos = rng.uniform(-0.2, 1.0, size=(n_points, max_obs)).astype(np.float32)
    idx = np.sort(rng.choice(n_points, size=min(n_view, n_points), replace=False)).astype(
        idx_dtype)
    u = _unit(rng, idx.size)
    near = rng.random(idx.size) < 0.2  # views along a stored one: cos alpha at the clip bound
    if near.any() and max_obs:
        u[near] = obs_u[idx[near].astype(np.int64), 0] * np.float32(1.0 + 1e-7)
    d = rng.uniform(0.5, 60.0, size=idx.size).astype(np.float32)
    cos_t = rng.uniform(-0.2, 1.0, size=idx.size).astype(np.float32)
    if rng.random() < 0.3 and idx.size:  # NaN entries: numpy's NaN rule of min / max / clip
        d[rng.integers(0, idx.size)] = np.nan
        obs_cos.reshape(-1)[rng.integers(0, obs_cos.size)] = np.nan
    n_slots = rng.integers(0, max_obs + 1, size=idx.size).astype(np.int32)
    return obs_u, obs_d, obs_cos, idx, u, d, cos_t, n_slots


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(1, 12), st.integers(0, 40),
       st.sampled_from([np.int32, np.int64]), st.sampled_from([20.0, 43.8, 1e6]))
def test_compiled_pair_weights_are_the_numpy_ones_byte_for_byte(
        seed: int, n_points: int, max_obs: int, n_view: int, idx_dtype: type,
        d_max_m: float) -> None:
    args = _case(seed, n_points, max_obs, n_view, idx_dtype)
    params = ReconParams()
    got = pair_weights(*args, params, d_max_m)
    ref = reference_pair_weights(*args, params, d_max_m)
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == r.dtype or g.dtype.kind == r.dtype.kind == "i"
        assert np.array_equal(g.astype(r.dtype), r, equal_nan=True)
        assert g.astype(r.dtype).tobytes() == r.tobytes()


def test_a_read_only_store_takes_the_numpy_form() -> None:
    args = list(_case(7, 30, 6, 20, np.int64))
    for k in range(3):
        args[k] = args[k].view()
        args[k].setflags(write=False)
    got = pair_weights(*args, ReconParams(), 43.8)  # type: ignore[arg-type]
    ref = reference_pair_weights(*args, ReconParams(), 43.8)  # type: ignore[arg-type]
    assert all(g.tobytes() == r.tobytes() for g, r in zip(got, ref, strict=True))


def test_a_state_grown_with_either_form_is_the_same(monkeypatch: pytest.MonkeyPatch) -> None:
    out = []
    for form in (pair_weights, reference_pair_weights):
        monkeypatch.setattr(reconstructability, "pair_weights", form)
        out.append(grown_state(5))
    assert out[0] == out[1]


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 40), st.integers(1, 70), st.integers(0, 40),
       st.sampled_from([np.int32, np.int64]), st.sampled_from([20.0, 43.8, 1e6]))
def test_pair_delta_h_is_the_reduceat_of_the_numpy_weights_byte_for_byte(
        seed: int, n_points: int, max_obs: int, n_view: int, idx_dtype: type,
        d_max_m: float) -> None:
    """max_obs up to 70: runs of every length numpy's pairwise sum treats apart (under 8,
    multiples of 8 and not, the planner's 64 slots)."""
    args = _case(seed, n_points, max_obs, n_view, idx_dtype)
    params = ReconParams()
    got = pair_delta_h(*args, params, d_max_m)
    ref = reference_pair_delta_h(*args, params, d_max_m)
    assert got.dtype == ref.dtype == np.float64 and got.shape == ref.shape
    assert got.tobytes() == ref.tobytes()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 30), st.sampled_from([3, 10, 70, 300]))
def test_slot_sums_are_np_add_reduceat_byte_for_byte(seed: int, n: int, longest: int) -> None:
    """Runs of 0 to 299 values (above 128 numpy's pairwise sum splits), signed zeros among
    them (numpy's sum of -0.0 values is -0.0), magnitudes far apart."""
    rng = np.random.default_rng(seed)
    ms = rng.integers(0, longest, n).astype(np.int32)
    w = (rng.normal(size=int(ms.sum())) * rng.choice([1e-3, 1.0, 1e6])).astype(np.float32)
    w[rng.random(w.size) < 0.1] = -0.0
    ref = np.zeros(n)
    nz = ms > 0
    if w.size:
        ref[nz] = np.add.reduceat(w.astype(np.float64), (np.cumsum(ms) - ms)[nz])
    assert slot_sums(w, ms).tobytes() == ref.tobytes()


@pytest.mark.parametrize("cap_h", [None, 6.0])
def test_a_state_queried_with_either_sum_is_the_same(cap_h: float | None,
                                                     monkeypatch: pytest.MonkeyPatch) -> None:
    """ReconState.query (eq. 15's c, and the marginal gain under a cap) through
    pair_delta_h and through its numpy twin: the same queries, the same grown state."""
    out = []
    for form in (pair_delta_h, reference_pair_delta_h):
        monkeypatch.setattr(reconstructability, "pair_delta_h", form)
        out.append(grown_state(5) if cap_h is None else grown_state(5, cap_h))
    assert len(out[0][1]) == 40
    assert out[0] == out[1]
