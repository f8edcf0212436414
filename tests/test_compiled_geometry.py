"""A view set's compiled per-point geometry (planner.recon.compiled_geometry, used by
``Visibility._store`` and ``view_geometry``) against the numpy forms, byte for byte: random
samples, normals and positions (samples at the position itself among them: the distance floors),
subsets and repeats of indices, empty sets; and the view sets a Visibility stores are the numpy
form's."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import grid_samples, town_scene

from planner.params import CameraParams
from planner.recon import (
    Camera,
    Visibility,
    reference_set_geometry,
    reference_unit_to_view,
    set_geometry,
    unit_to_view,
    view_geometry,
)


def _case(seed: int, n_samples: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    points = rng.uniform(-50, 50, size=(n_samples, 3)) * rng.choice([1e-6, 1.0, 1e3])
    normals = rng.normal(size=(n_samples, 3))
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    p = rng.uniform(-50, 50, size=3)
    if n_samples:
        points[0] = p  # distance 0: the floors of the divisions
    return points, normals, p


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 500))
def test_set_geometry_is_the_numpy_form_bit_for_bit(seed: int, n_samples: int) -> None:
    points, normals, p = _case(seed, n_samples)
    rng = np.random.default_rng(seed + 1)
    idx = rng.integers(0, max(n_samples, 1), size=n_samples if n_samples else 0)
    got = set_geometry(points, normals, idx, p)
    ref = reference_set_geometry(points, normals, idx, p)
    for g, r in zip(got, ref, strict=True):
        assert g.dtype == r.dtype == np.float32 and g.shape == r.shape
        assert g.tobytes() == r.tobytes()


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 500))
def test_unit_to_view_is_the_numpy_form_bit_for_bit(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    off = (rng.normal(size=(n, 3)) * rng.choice([1e-12, 1.0, 100.0])).astype(np.float32)
    d = np.sqrt((off.astype(np.float64) ** 2).sum(axis=1)).astype(np.float32)
    if n:
        off[0], d[0] = 0.0, 0.0  # the 1e-9 floor
    got = unit_to_view(off, d)
    ref = reference_unit_to_view(off, d)
    assert got.dtype == ref.dtype == np.float32 and got.shape == ref.shape
    assert got.tobytes() == ref.tobytes()


def test_stored_view_sets_are_the_numpy_forms() -> None:
    mesh = town_scene(2, 30.0, seed=3)
    smp = grid_samples(mesh, 4.0, seed=1)
    vis = Visibility(mesh, smp, Camera(CameraParams()))
    rng = np.random.default_rng(4)
    lo, hi = mesh.bounds
    up = np.array([0.0, 0.0, 1.0])
    seen = 0
    for pos in rng.uniform(np.asarray(lo) + 3 * up, np.asarray(hi) + 15 * up, (5, 3)):
        vs = vis.view_set(pos)
        off, dist, cos_inc = reference_set_geometry(vis.points, vis.normals, vs.indices, pos)
        assert vs.offsets.tobytes() == off.tobytes()
        assert vs.dist_m.tobytes() == dist.tobytes()
        assert vs.cos_incidence.tobytes() == cos_inc.tobytes()
        sel = np.arange(0, vs.size, 3)
        _, u, _, _ = view_geometry(vs, sel)
        assert u.tobytes() == reference_unit_to_view(off[sel], dist[sel]).tobytes()
        seen += vs.size
    assert seen > 0
