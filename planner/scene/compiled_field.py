"""The clearance field's construction compiled (numba): ``mark_nodes`` and ``signed_field``.

``SafeSpace`` (planner.scene.space) builds its float32 node field once per scene and process:
the nodes nearest a lattice of surface points are marked, then every node gets its Euclidean
distance to the nearest marked node (``scipy.ndimage.distance_transform_edt(~marked,
sampling=h)``), negated on interior nodes. That numpy/scipy form (``reference_mark_nodes``,
``reference_signed_field``) stays the reference twin; these kernels compute **the same bits**:

- *marking*: per point and axis ``(p - origin) / h`` (float64, numpy's elementwise order),
  rounded half to even (``np.rint``), truncated to an integer (``astype(np.int64)``); a point
  whose three indices are all inside the grid marks its node (the numpy form's ``ok`` mask).
- *distances*: the exact squared distance in nodes, ``n = dx^2 + dy^2 + dz^2`` to the nearest
  marked node, by the separable lower envelope of parabolas of Meijster, Roerdink and Hesselink
  (2000), one pass per axis, in int64 (the envelope's break points by floor division: exact).
  scipy's result for a node is ``sqrt(((dx h)^2 + (dy h)^2) + (dz h)^2)`` for the feature it
  found (its own exact transform, which may pick another feature at the same ``n``). When
  ``h`` is a power of two every product and sum there is exact, so scipy's value is
  ``sqrt(n * h * h)`` whichever feature it picked, and the kernel computes exactly that
  (correctly rounded ``sqrt`` both), then ``-d`` on interior nodes and the rounding to float32
  (numpy's ``np.where(interior, -d, d).astype(np.float32)``). For any other ``h`` (a voxel
  coarsened by ``field_max_voxels``, or set so) or a grid without a marked node,
  ``signed_field`` takes the scipy form.

Cost (castle's 251 x 251 x 70 nodes, 2.9 M lattice points): scipy's transform ~0.5 s, the
marking ~0.2 s, and the transform's temporaries (~30 bytes a node) are fresh memory a process
pays for on first touch. ``nogil`` as every kernel of planner.search.jit.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import ndimage

from planner.arrays import BoolArray, Float32Array, FloatArray
from planner.search.jit import kernel_array, njit

_NONE = np.int64(1) << np.int64(40)  # "no marked node on this line": above any real n


@njit
def _mark(marked: np.ndarray, pts: FloatArray, origin: FloatArray, voxel: float) -> None:
    """marked[rint((p - origin) / voxel)] = True for each point p of pts (n, 3) in the grid."""
    n0, n1, n2 = marked.shape
    hi0, hi1, hi2 = float(n0), float(n1), float(n2)
    for i in range(pts.shape[0]):
        r0 = np.rint((pts[i, 0] - origin[0]) / voxel)
        r1 = np.rint((pts[i, 1] - origin[1]) / voxel)
        r2 = np.rint((pts[i, 2] - origin[2]) / voxel)
        # in the float domain (NaN and huge values fail it), then the exact casts of whole
        # numbers, as the reference does
        if 0.0 <= r0 < hi0 and 0.0 <= r1 < hi1 and 0.0 <= r2 < hi2:
            marked[int(r0), int(r1), int(r2)] = True


@njit
def _envelope(g: np.ndarray, n: int, s: np.ndarray, t: np.ndarray, out: np.ndarray) -> None:
    """out[u] = min over i of (u - i)^2 + g[i], u, i < n (Meijster et al.'s second phase, for
    any int64 g; ``_NONE`` and above: no marked node there). s, t: (>= n,) int64 scratch."""
    q = 0
    s[0] = 0
    t[0] = 0
    for u in range(1, n):
        gu = g[u]
        while q >= 0 and (t[q] - s[q]) ** 2 + g[s[q]] > (t[q] - u) ** 2 + gu:
            q -= 1
        if q < 0:
            q = 0
            s[0] = u
            t[0] = 0
        else:
            sq = s[q]
            w = 1 + (u * u - sq * sq + gu - g[sq]) // (2 * (u - sq))
            if w < n:
                q += 1
                s[q] = u
                t[q] = w
    for u in range(n - 1, -1, -1):
        out[u] = (u - s[q]) ** 2 + g[s[q]]
        if u == t[q]:
            q -= 1


@njit
def _squared_distances(marked: np.ndarray) -> np.ndarray:
    """(n0, n1, n2) int64: each node's squared distance, in nodes, to the nearest marked node
    (``_NONE`` or more where there is none)."""
    n0, n1, n2 = marked.shape
    m = max(n0, n1, n2)
    g = np.empty(m, dtype=np.int64)
    out = np.empty(m, dtype=np.int64)
    s = np.empty(m, dtype=np.int64)
    t = np.empty(m, dtype=np.int64)
    sq = np.empty((n0, n1, n2), dtype=np.int64)
    for i0 in range(n0):  # the last axis: 0 on marked nodes
        for i1 in range(n1):
            for i2 in range(n2):
                g[i2] = 0 if marked[i0, i1, i2] else _NONE
            _envelope(g, n2, s, t, out)
            for i2 in range(n2):
                sq[i0, i1, i2] = out[i2]
    for i0 in range(n0):
        for i2 in range(n2):
            for i1 in range(n1):
                g[i1] = sq[i0, i1, i2]
            _envelope(g, n1, s, t, out)
            for i1 in range(n1):
                sq[i0, i1, i2] = out[i1]
    for i1 in range(n1):
        for i2 in range(n2):
            for i0 in range(n0):
                g[i0] = sq[i0, i1, i2]
            _envelope(g, n0, s, t, out)
            for i0 in range(n0):
                sq[i0, i1, i2] = out[i0]
    return sq


@njit
def _signed(marked: np.ndarray, interior: np.ndarray, h2: float) -> np.ndarray:
    """float32 ``sqrt(n * h2)``, negated on interior nodes."""
    sq = _squared_distances(marked)
    n0, n1, n2 = marked.shape
    field = np.empty((n0, n1, n2), dtype=np.float32)
    for i0 in range(n0):
        for i1 in range(n1):
            for i2 in range(n2):
                d = math.sqrt(float(sq[i0, i1, i2]) * h2)
                field[i0, i1, i2] = -d if interior[i0, i1, i2] else d
    return field


def reference_mark_nodes(marked: BoolArray, pts: FloatArray, origin_m: FloatArray,
                         voxel_m: float) -> None:
    """``mark_nodes`` in numpy (its twin): marked (n0, n1, n2) bool, pts (m, 3) metres."""
    r = np.rint((pts - origin_m) / voxel_m)
    # bounds in the float domain (NaN and huge values fail them), then exact casts
    ok = np.all((r >= 0) & (r < np.array(marked.shape)), axis=1)
    idx = r[ok].astype(np.int64)
    marked[idx[:, 0], idx[:, 1], idx[:, 2]] = True


def mark_nodes(marked: BoolArray, pts: FloatArray, origin_m: FloatArray, voxel_m: float) -> None:
    """Mark (in place) the node of marked (n0, n1, n2) bool, C-contiguous, nearest each point
    of pts (m, 3) metres ENU that lies in the grid (module docstring)."""
    if not (marked.flags.c_contiguous and marked.flags.writeable):
        reference_mark_nodes(marked, pts, origin_m, voxel_m)
        return
    _mark(marked, kernel_array(pts), kernel_array(origin_m), float(voxel_m))


def reference_signed_field(marked: BoolArray, interior: BoolArray, voxel_m: float
                           ) -> Float32Array:
    """``signed_field`` by scipy's exact distance transform (its twin)."""
    d = ndimage.distance_transform_edt(~marked, sampling=voxel_m)
    return np.where(interior, -d, d).astype(np.float32)


def exact_power_of_two(x: float) -> bool:
    """x is 2^k with |k| <= 20 (every product of node distances with it is exact)."""
    mant, exp = math.frexp(x)
    return mant == 0.5 and -20 <= exp <= 21


def signed_field(marked: BoolArray, interior: BoolArray, voxel_m: float) -> Float32Array:
    """(n0, n1, n2) float32: each node's distance in metres to the nearest marked node (nodes
    ``voxel_m`` apart), negative on interior nodes; the bits of ``reference_signed_field``
    (module docstring). marked, interior: (n0, n1, n2) bool."""
    if not exact_power_of_two(float(voxel_m)) or not marked.any():
        return reference_signed_field(marked, interior, voxel_m)
    h = float(voxel_m)
    return _signed(np.ascontiguousarray(marked), np.ascontiguousarray(interior), h * h)


__all__ = ["exact_power_of_two", "mark_nodes", "reference_mark_nodes",
           "reference_signed_field", "signed_field"]
