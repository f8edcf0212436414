"""A view set's per-point geometry compiled (numba): ``set_geometry`` (the offsets, distances
and incidence cosines ``Visibility`` stores with a position's ``VisibleSet``, ~7500 sets a
town plan) and ``unit_to_view`` (the unit vectors point -> view of ``view_geometry``, ~13500
calls). Each numpy form is a dozen calls on arrays of a few hundred to a few thousand points;
here one loop.

**The same bits as the numpy forms** (``reference_set_geometry``, ``reference_unit_to_view``,
which they replaced), by the same IEEE operations in the same order: ``off = s - p`` (float64),
``dist = sqrt((o0 o0 + o1 o1) + o2 o2)``, ``cos = -((o0 n0 + o1 n1) + o2 n2) / max(dist,
1e-12)`` (numpy's element-wise expressions, left to right; ``x ** 2`` is ``x * x`` in numpy),
each rounded to float32 as ``astype`` rounds; and ``u = -off / max(d, 1e-9)`` in float32. No
fast-math (planner.search.jit). Tested byte for byte (tests/test_compiled_geometry.py).
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import Float32Array, FloatArray, IntArray
from planner.search.jit import kernel_array, kernel_ready, njit

_INT64 = np.dtype(np.int64)
_FLOAT32 = np.dtype(np.float32)


@njit
def _set_geometry(points: FloatArray, normals: FloatArray, idx: IntArray, p: FloatArray,
                  off32: Float32Array, dist32: Float32Array, cos32: Float32Array) -> None:
    p0, p1, p2 = p[0], p[1], p[2]
    for i in range(idx.shape[0]):
        s = idx[i]
        o0, o1, o2 = points[s, 0] - p0, points[s, 1] - p1, points[s, 2] - p2
        d = math.sqrt((o0 * o0 + o1 * o1) + o2 * o2)
        c = -((o0 * normals[s, 0] + o1 * normals[s, 1]) + o2 * normals[s, 2])
        c /= max(d, 1e-12)
        off32[i, 0] = o0
        off32[i, 1] = o1
        off32[i, 2] = o2
        dist32[i] = d
        cos32[i] = c


def set_geometry(points: FloatArray, normals: FloatArray, idx: IntArray, p: FloatArray
                 ) -> tuple[Float32Array, Float32Array, Float32Array]:
    """(offsets s - p (n, 3), distances (n,), incidence cosines n . (p - s) / |p - s| (n,)),
    float32, of the samples ``idx`` (n,) of points / unit normals (N, 3) float64 seen from p
    (3,) float64 metres ENU."""
    n = idx.shape[0]
    off32 = np.empty((n, 3), dtype=np.float32)
    dist32 = np.empty(n, dtype=np.float32)
    cos32 = np.empty(n, dtype=np.float32)
    _set_geometry(kernel_array(points), kernel_array(normals), kernel_ready(idx, _INT64),
                  kernel_array(p), off32, dist32, cos32)
    return off32, dist32, cos32


def reference_set_geometry(points: FloatArray, normals: FloatArray, idx: IntArray,
                           p: FloatArray) -> tuple[Float32Array, Float32Array, Float32Array]:
    """``set_geometry`` in numpy (its twin, and the form ``Visibility._store`` had)."""
    off = np.take(points, idx, axis=0) - p  # np.take: faster than fancy indexing
    nrm = np.take(normals, idx, axis=0)
    dist = np.sqrt(off[:, 0] ** 2 + off[:, 1] ** 2 + off[:, 2] ** 2)
    cos_inc = -(off[:, 0] * nrm[:, 0] + off[:, 1] * nrm[:, 1] + off[:, 2] * nrm[:, 2])
    cos_inc /= np.maximum(dist, 1e-12)
    return off.astype(np.float32), dist.astype(np.float32), cos_inc.astype(np.float32)


@njit
def _unit_to_view(off: Float32Array, d: Float32Array, out: Float32Array) -> None:
    tiny = np.float32(1e-9)
    for i in range(off.shape[0]):
        di = max(d[i], tiny)
        out[i, 0] = -off[i, 0] / di
        out[i, 1] = -off[i, 1] / di
        out[i, 2] = -off[i, 2] / di


def unit_to_view(off: Float32Array, d: Float32Array) -> Float32Array:
    """(n, 3) float32 unit vectors point -> view ``-off / max(d, 1e-9)`` of the float32 offsets
    off (n, 3) (point - view) and distances d (n,)."""
    out = np.empty((off.shape[0], 3), dtype=np.float32)
    _unit_to_view(kernel_ready(off, _FLOAT32), kernel_ready(d, _FLOAT32), out)
    return out


def reference_unit_to_view(off: Float32Array, d: Float32Array) -> Float32Array:
    """``unit_to_view`` in numpy (its twin, and the form ``view_geometry`` had)."""
    return (-off / np.maximum(d, np.float32(1e-9))[:, None]).astype(np.float32)


__all__ = ["reference_set_geometry", "reference_unit_to_view", "set_geometry", "unit_to_view"]
