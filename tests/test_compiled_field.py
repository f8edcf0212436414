"""The clearance field's compiled construction (planner.scene.compiled_field) against its numpy /
scipy twins, bit for bit: the marking of random points (on node half-way points, outside the
grid, not finite), the distance transform of random grids of every small shape and density
(one marked node, lines and planes without one, all marked) at power-of-two voxels, the scipy
form taken for any other voxel, and a built-in scene's whole field."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.scene import (
    exact_power_of_two,
    mark_nodes,
    reference_mark_nodes,
    reference_signed_field,
    signed_field,
)


def _grid(seed: int, shape: tuple[int, int, int], density: float) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    marked = rng.random(shape) < density
    if not marked.any():
        marked[tuple(int(rng.integers(0, n)) for n in shape)] = True
    return marked, rng.random(shape) < 0.3


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.tuples(st.integers(1, 12), st.integers(1, 12),
                                            st.integers(1, 12)),
       st.sampled_from([0.0, 0.01, 0.1, 0.5, 1.0]), st.sampled_from([0.25, 0.5, 1.0, 2.0, 4.0]))
def test_the_compiled_transform_is_scipys_bit_for_bit(
        seed: int, shape: tuple[int, int, int], density: float, voxel: float) -> None:
    marked, interior = _grid(seed, shape, density)
    out = signed_field(marked, interior, voxel)
    ref = reference_signed_field(marked, interior, voxel)
    assert out.dtype == ref.dtype == np.float32 and out.tobytes() == ref.tobytes()


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2**32 - 1), st.tuples(st.integers(1, 9), st.integers(1, 9),
                                            st.integers(1, 9)))
def test_the_squared_distances_are_the_brute_force_minimum(
        seed: int, shape: tuple[int, int, int]) -> None:
    """The envelope's n against every marked node (ties of n at other features included)."""
    marked, interior = _grid(seed, shape, 0.05)
    feats = np.argwhere(marked)
    nodes = np.indices(shape).reshape(3, -1).T
    n = ((nodes[:, None, :] - feats[None, :, :]) ** 2).sum(axis=2).min(axis=1)
    expect = np.where(interior.ravel(), -np.sqrt(n * 1.0), np.sqrt(n * 1.0)).astype(np.float32)
    assert signed_field(marked, interior, 1.0).ravel().tobytes() == expect.tobytes()


def test_other_voxels_take_the_scipy_form() -> None:
    assert exact_power_of_two(1.0) and exact_power_of_two(0.5) and exact_power_of_two(4.0)
    assert not exact_power_of_two(0.73) and not exact_power_of_two(3.0)
    marked, interior = _grid(3, (7, 8, 9), 0.05)
    for voxel in (0.73, 1.1, 3.0):
        assert signed_field(marked, interior, voxel).tobytes() == \
            reference_signed_field(marked, interior, voxel).tobytes()


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.tuples(st.integers(1, 8), st.integers(1, 8),
                                            st.integers(1, 8)), st.integers(0, 200),
       st.sampled_from([0.3, 0.5, 1.0, 1.7]))
def test_the_compiled_marking_is_numpys(seed: int, shape: tuple[int, int, int], n: int,
                                        voxel: float) -> None:
    """Points anywhere around the grid, a third of them on half-way points between nodes
    (rint's ties to even), some not finite, some beyond int64."""
    rng = np.random.default_rng(seed)
    origin = rng.normal(size=3) * 20.0
    g = rng.uniform(-2.0, np.array(shape) + 1.0, size=(n, 3))
    half = rng.random(n) < 0.33
    g[half] = np.floor(g[half]) + 0.5
    pts = origin + g * voxel
    pts[rng.random(n) < 0.02] = np.nan
    pts[rng.random(n) < 0.02] = rng.choice([-1e300, 1e300])  # beyond int64: no node
    a, b = np.zeros(shape, dtype=bool), np.zeros(shape, dtype=bool)
    mark_nodes(a, pts, origin, voxel)
    reference_mark_nodes(b, pts, origin, voxel)
    assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("name", ["town"])
def test_a_scenes_field_is_the_numpy_fields(name: str, monkeypatch: pytest.MonkeyPatch) -> None:
    import planner.scene.compiled_field as cf
    from planner.params import PlannerParams
    from planner.scene import SafeSpace, build_scene

    scene, params = build_scene(name), PlannerParams()
    fast = SafeSpace(scene, params).field
    monkeypatch.setattr(cf, "mark_nodes", reference_mark_nodes)
    monkeypatch.setattr(cf, "signed_field", reference_signed_field)
    ref = SafeSpace(scene, params).field
    assert fast.dtype == ref.dtype and fast.tobytes() == ref.tobytes()
