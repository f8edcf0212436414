"""delta's compiled range and incidence tests (planner.recon.compiled_range, used by
planner.recon.visible_pairs) against the numpy form ``reference_range_pairs``, pair for pair and
in the same order: random positions and samples, samples placed on the range and incidence
boundaries, subsets and repeats of positions, empty inputs; and ``VisiblePairs.find`` on a town
of boxes gives the same pairs with either form."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import grid_samples, town_scene

import planner.recon.compiled_range as compiled_range
from planner.params import CameraParams
from planner.recon import (
    Camera,
    Occlusion,
    Visibility,
    range_pairs,
    ray_inputs,
    reference_range_pairs,
    reference_ray_inputs,
)


def _case(seed: int, n_pos: int, n_samples: int) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-40, 40, size=(n_pos, 3))
    points = rng.uniform(-40, 40, size=(n_samples, 3))
    normals = rng.normal(size=(n_samples, 3))
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    d2max = float(rng.uniform(10.0, 60.0)) ** 2
    cos_min = float(rng.uniform(-0.2, 0.5))
    if n_pos and n_samples:
        # some samples exactly on the range boundary and near the incidence boundary of a
        # position (the numpy form's own d2 and cos * sqrt(d2) for them)
        k = min(n_samples, 8)
        r = int(rng.integers(n_pos))
        vec = positions[r][None, :] - points[:k]
        d2 = np.einsum("nj,nj->n", vec, vec)
        d2max = float(d2[0])
        dots = np.einsum("nj,nj->n", vec, normals[:k])
        cos_min = float(dots[1] / np.sqrt(d2[1])) if k > 1 else cos_min
    return positions, points, normals, d2max, cos_min


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 12), st.integers(0, 400))
def test_range_pairs_are_the_numpy_forms(seed: int, n_pos: int, n_samples: int) -> None:
    positions, points, normals, d2max, cos_min = _case(seed, n_pos, n_samples)
    rng = np.random.default_rng(seed + 1)
    rows = rng.integers(0, max(n_pos, 1), size=int(rng.integers(0, n_pos + 1))).astype(np.int64)
    near = np.sort(rng.choice(n_samples, size=int(rng.integers(0, n_samples + 1)),
                              replace=False)).astype(np.int64)
    near.setflags(write=bool(seed % 2))  # the grid's blocks are read-only; either works
    got = range_pairs(positions, rows, points, normals, near, d2max, cos_min)
    ref = reference_range_pairs(positions, rows, points, normals, near, d2max, cos_min)
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == np.int64
        assert g.tolist() == r.tolist()


def test_boundaries_are_decided_as_numpy_decides_them() -> None:
    positions, points, normals, d2max, cos_min = _case(5, 3, 50)
    rows = np.arange(3, dtype=np.int64)
    near = np.arange(50, dtype=np.int64)
    got = range_pairs(positions, rows, points, normals, near, d2max, cos_min)
    ref = reference_range_pairs(positions, rows, points, normals, near, d2max, cos_min)
    assert got[1].tolist() == ref[1].tolist() and got[0].tolist() == ref[0].tolist()
    assert len(ref[0]) > 0  # the case has pairs (the test can fail)


@pytest.mark.parametrize("batch", [1, 7, 40])
def test_find_is_the_same_with_the_numpy_form(batch: int, monkeypatch: pytest.MonkeyPatch
                                              ) -> None:
    mesh = town_scene(2, 30.0, seed=3)
    smp = grid_samples(mesh, 4.0, seed=1)
    vis = Visibility(mesh, smp, Camera(CameraParams()))
    rng = np.random.default_rng(batch)
    lo, hi = mesh.bounds
    up = np.array([0.0, 0.0, 1.0])
    positions = rng.uniform(np.asarray(lo) + 3 * up, np.asarray(hi) + 15 * up, (batch, 3))
    got = vis._pairs.find(positions)
    monkeypatch.setattr(compiled_range, "range_pairs", reference_range_pairs)
    ref = vis._pairs.find(positions)
    assert len(ref[0]) > 0
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == r.dtype and g.tolist() == r.tolist()


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 10), st.integers(0, 300))
def test_ray_inputs_are_the_numpy_forms_bit_for_bit(seed: int, n_pos: int, n_rays: int) -> None:
    rng = np.random.default_rng(seed)
    positions = rng.uniform(-60, 60, size=(max(n_pos, 1), 3)) * rng.choice([1e-3, 1.0, 1e4])
    targets = rng.uniform(-60, 60, size=(40, 3))
    cand = rng.integers(0, len(positions), size=n_rays)
    samp = rng.integers(0, len(targets), size=n_rays)
    if n_rays:
        targets[samp[0]] = positions[cand[0]]  # a zero-length ray: the 1e-12 floor
    shift = rng.uniform(-100, 100, size=3)
    got = ray_inputs(positions, cand, targets, samp, shift)
    ref = reference_ray_inputs(positions, cand, targets, samp, shift)
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == r.dtype == np.float32 and g.shape == r.shape
        assert g.tobytes() == r.tobytes()


def test_blocked_pairs_is_blocked_of_the_gathered_rays() -> None:
    mesh = town_scene(2, 30.0, seed=3)
    smp = grid_samples(mesh, 4.0, seed=1)
    occ = Occlusion(mesh)
    rng = np.random.default_rng(2)
    lo, hi = mesh.bounds
    up = np.array([0.0, 0.0, 1.0])
    positions = rng.uniform(np.asarray(lo) + 3 * up, np.asarray(hi) + 15 * up, (20, 3))
    cand = rng.integers(0, 20, size=3000)
    samp = rng.integers(0, len(smp.points), size=3000)
    got = occ.blocked_pairs(positions, cand, smp.points, samp)
    ref = occ.blocked(positions[cand], smp.points[samp])
    assert got.tolist() == ref.tolist()
    assert 0 < int(got.sum()) < len(got)  # some rays blocked, some not
