"""The clearance field's compiled look-up (planner.scene.compiled_clearance) against scipy's
``map_coordinates`` (``SafeSpace.reference_clearance_m``), bit for bit: random float32 fields
of every small shape (axes of 1 and 2 nodes among them), points anywhere in the grid, on its
nodes, on its upper faces and corners, and batches with points outside it (or not finite),
which the kernel hands back to the numpy form."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy import ndimage

from planner.scene import trilinear_clearance


def _scipy(field: np.ndarray, pts: np.ndarray, origin: np.ndarray, voxel: float) -> np.ndarray:
    """What ``SafeSpace.reference_clearance_m`` computes for points inside the grid."""
    g = (pts - origin) / voxel
    return np.asarray(ndimage.map_coordinates(field, g.T, order=1, mode="nearest",
                                              prefilter=False), dtype=np.float64)


def _case(seed: int, shape: tuple[int, int, int], n: int, dtype: type = np.float32
          ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    rng = np.random.default_rng(seed)
    field = (rng.normal(size=shape) * rng.choice([0.1, 5.0, 40.0])).astype(dtype)
    voxel = float(rng.choice([0.5, 0.73, 1.0, 2.0]))
    origin = rng.normal(size=3) * 30.0
    hi = (np.array(shape) - 1) * voxel
    u = rng.random((n, 3))
    kind = rng.integers(0, 4, size=n)
    u[kind == 1] = np.round(u[kind == 1] * (np.array(shape) - 1)) / np.maximum(
        np.array(shape) - 1, 1)  # on nodes
    u[kind == 2, rng.integers(0, 3)] = 1.0  # on an upper face
    u[kind == 3] = 1.0  # the upper corner
    return field, origin + u * hi, origin, voxel


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.tuples(st.integers(1, 6), st.integers(1, 6),
                                            st.integers(1, 6)), st.integers(0, 60),
       st.sampled_from([np.float32, np.float64]))
def test_the_compiled_lookup_is_map_coordinates_bit_for_bit(
        seed: int, shape: tuple[int, int, int], n: int, dtype: type) -> None:
    """float32: the scene's field; float64 shows the unrounded sum (every weight and product
    in scipy's order)."""
    field, pts, origin, voxel = _case(seed, shape, n, dtype)
    inside = np.all(((pts - origin) / voxel >= 0) & ((pts - origin) / voxel
                                                       <= np.array(shape) - 1), axis=1)
    pts = pts[inside]  # float rounding of origin + u * hi can leave the grid by an ulp
    out = trilinear_clearance(field, pts, origin, voxel)
    assert out is not None
    ref = _scipy(field, pts, origin, voxel)
    assert out.dtype == ref.dtype and out.tobytes() == ref.tobytes()


def test_a_batch_with_a_point_outside_the_grid_is_handed_back() -> None:
    field, pts, origin, voxel = _case(1, (4, 5, 6), 10)
    for bad in ([origin - 1.0], [origin + 100.0], [np.array([np.nan, 0.0, 0.0])]):
        assert trilinear_clearance(field, np.concatenate([pts, bad]), origin, voxel) is None
    assert trilinear_clearance(field, pts[:0], origin, voxel) is not None  # empty: nothing out


def test_the_scene_space_lookup_equals_its_reference() -> None:
    """SafeSpace.clearance_m (compiled in the grid) is reference_clearance_m on a built-in scene,
    for points inside and outside the grid."""
    from planner.params import PlannerParams
    from planner.scene import SafeSpace, build_scene

    space = SafeSpace(build_scene("demo"), PlannerParams())
    rng = np.random.default_rng(5)
    lo, hi = space.grid_bounds_m
    inside = lo + rng.random((500, 3)) * (hi - lo)
    outside = np.concatenate([inside[:5], [hi + 3.0]])
    for pts in (inside, outside, inside.reshape(10, 50, 3)):
        a, b = space.clearance_m(pts), space.reference_clearance_m(pts)
        assert a.shape == b.shape == pts.shape[:-1] and a.tobytes() == b.tobytes()
