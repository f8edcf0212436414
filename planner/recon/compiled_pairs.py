"""The gathers and products of the pair weight w(s, v, v_j) (paper eq. 1-4,
``planner.recon.pair_weights``) compiled (numba): ``pair_inputs`` and ``pair_products``.

``reference_pair_weights`` (numpy) forms, for every valid (point, slot) pair, the slot's flat
index, the clipped cos(alpha) of the two unit vectors, the distance term and the lower cos theta
by about twenty numpy calls on arrays of the pairs (repeats, six row gathers, the products),
then alpha = arccos, the two sigmoids as tanh, and their product. The calls' fixed cost and
the gathered copies are most of its time on a plan's arrays (thousands to tens of thousands of
pairs per call, ~10000 calls a plan). Here one loop over the pairs forms the flat index, the
cos(alpha), the distance term ``1 - min(d_max_pair / d_max, 1)`` and ``min(cos theta)``
(``pair_inputs``), numpy's own float32 ``arccos`` and ``tanh`` stay (numpy's SIMD forms; a
compiled ``acosf`` / ``tanhf`` is not the same bits), and a second loop multiplies the factors
in numpy's order (``pair_products``).

**The same bits as the numpy form**, by the same IEEE float32 operations in the same order:
cos(alpha) = ((u0 v0) + (u1 v1)) + (u2 v2), each product and sum rounded to float32, then
``np.clip(., -1, 1)`` with numpy's NaN rule; ``np.maximum`` / ``np.minimum`` with numpy's NaN
rule; the distance ratio multiplied by the float32 of 1 / d_max; the weight as
``((((t1 + 1) (t2 + 1)) 0.25) w3) cos_min`` in float32. No fast-math (planner.search.jit: no
contraction into fused multiply-adds). Tested against ``reference_pair_weights`` on random
stores and views, byte for byte (tests/test_compiled_pairs.py).
"""

from __future__ import annotations

from typing import Any, TypeAlias

import numpy as np
from numpy.typing import NDArray

from planner.arrays import Float32Array, FloatArray, IntArray
from planner.search.jit import kernel_ready, njit

_AnyInt: TypeAlias = NDArray[np.integer[Any]]


@njit
def _min32(a: np.float32, b: np.float32) -> np.float32:
    """``np.minimum`` of two float32 values (a NaN wins)."""
    return a if (a <= b or a != a) else b


@njit
def _max32(a: np.float32, b: np.float32) -> np.float32:
    """``np.maximum`` of two float32 values (a NaN wins)."""
    return a if (a >= b or a != a) else b


@njit
def _pair_inputs(obs_u: Float32Array, obs_d: Float32Array, obs_cos: Float32Array,
                 idx: IntArray, u: Float32Array, d: Float32Array, cos_t: Float32Array,
                 n_slots: IntArray, max_obs: int, inv_d_max: np.float32, total: int
                 ) -> tuple[IntArray, IntArray, Float32Array, Float32Array, Float32Array]:
    """(rows, lin, clipped cos alpha, distance term, min cos theta), each (total,)."""
    rows = np.empty(total, dtype=np.int64)
    lin = np.empty(total, dtype=np.int64)
    cos_a = np.empty(total, dtype=np.float32)
    w3 = np.empty(total, dtype=np.float32)
    cmin = np.empty(total, dtype=np.float32)
    lo, hi = np.float32(-1.0), np.float32(1.0)
    k = 0
    for i in range(idx.shape[0]):
        base = np.int64(idx[i]) * max_obs
        ui0, ui1, ui2 = u[i, 0], u[i, 1], u[i, 2]
        di, ci = d[i], cos_t[i]
        for s in range(n_slots[i]):
            j = base + s
            rows[k] = i
            lin[k] = j
            c = obs_u[j, 0] * ui0
            c += obs_u[j, 1] * ui1
            c += obs_u[j, 2] * ui2
            cos_a[k] = _min32(_max32(c, lo), hi)
            dm = _max32(obs_d[j], di)
            w3[k] = hi - _min32(dm * inv_d_max, hi)
            cmin[k] = _min32(obs_cos[j], ci)
            k += 1
    return rows, lin, cos_a, w3, cmin


@njit
def _slot_inputs(obs_u: Float32Array, obs_d: Float32Array, obs_cos: Float32Array,
                 idx: IntArray, u: Float32Array, d: Float32Array, cos_t: Float32Array,
                 n_slots: IntArray, max_obs: int, inv_d_max: np.float32, total: int
                 ) -> tuple[Float32Array, Float32Array, Float32Array]:
    """``_pair_inputs`` without the rows and flat indices (the gains need only the sums)."""
    cos_a = np.empty(total, dtype=np.float32)
    w3 = np.empty(total, dtype=np.float32)
    cmin = np.empty(total, dtype=np.float32)
    lo, hi = np.float32(-1.0), np.float32(1.0)
    k = 0
    for i in range(idx.shape[0]):
        base = np.int64(idx[i]) * max_obs
        ui0, ui1, ui2 = u[i, 0], u[i, 1], u[i, 2]
        di, ci = d[i], cos_t[i]
        for s in range(n_slots[i]):
            j = base + s
            c = obs_u[j, 0] * ui0
            c += obs_u[j, 1] * ui1
            c += obs_u[j, 2] * ui2
            cos_a[k] = _min32(_max32(c, lo), hi)
            dm = _max32(obs_d[j], di)
            w3[k] = hi - _min32(dm * inv_d_max, hi)
            cmin[k] = _min32(obs_cos[j], ci)
            k += 1
    return cos_a, w3, cmin


def slot_inputs(obs_u: Float32Array, obs_d: Float32Array, obs_cos: Float32Array,
                idx: _AnyInt, u: Float32Array, d: Float32Array, cos_t: Float32Array,
                n_slots: _AnyInt, total: int, d_max_m: float
                ) -> tuple[Float32Array, Float32Array, Float32Array]:
    """``pair_inputs``' cos alpha, distance term and min cos theta (T,), without its rows and
    flat indices."""
    max_obs = obs_d.shape[1]
    return _slot_inputs(obs_u.reshape(-1, 3), obs_d.reshape(-1), obs_cos.reshape(-1),
                        _arg(idx, np.int64), _arg(u, np.float32), _arg(d, np.float32),
                        _arg(cos_t, np.float32), _arg(n_slots, np.int64), max_obs,
                        np.float32(1.0 / d_max_m), total)


def pair_inputs(obs_u: Float32Array, obs_d: Float32Array, obs_cos: Float32Array,
                idx: _AnyInt, u: Float32Array, d: Float32Array, cos_t: Float32Array,
                n_slots: _AnyInt, total: int, d_max_m: float
                ) -> tuple[IntArray, IntArray, Float32Array, Float32Array, Float32Array]:
    """rows (T,) positions in idx, lin (T,) flat slot indices into the (n, m) store, cos alpha
    (T,) clipped to [-1, 1], the distance term 1 - min(max(d_slot, d) / d_max, 1) (T,) and
    min(cos theta) (T,), float32, T = total = n_slots.sum(); the store as pair_weights takes it
    (C-contiguous float32)."""
    max_obs = obs_d.shape[1]
    return _pair_inputs(obs_u.reshape(-1, 3), obs_d.reshape(-1), obs_cos.reshape(-1),
                        _arg(idx, np.int64), _arg(u, np.float32), _arg(d, np.float32),
                        _arg(cos_t, np.float32), _arg(n_slots, np.int64), max_obs,
                        np.float32(1.0 / d_max_m), total)


def _arg(x: np.ndarray, dtype: type) -> np.ndarray:
    """x as a C-contiguous, aligned, writeable array of dtype (a copy only where it is not one):
    one compiled specialisation (planner.search.jit.kernel_ready)."""
    return kernel_ready(x, dtype)


@njit
def _pair_products(t1: Float32Array, t2: Float32Array, w3: Float32Array,
                   cmin: Float32Array) -> None:
    """t1[k] = ((((t1 + 1) (t2 + 1)) 0.25) w3) cmin, in float32, in place."""
    one, quarter = np.float32(1.0), np.float32(0.25)
    for k in range(t1.shape[0]):
        w = t1[k] + one
        w *= t2[k] + one
        w *= quarter
        w *= w3[k]
        w *= cmin[k]
        t1[k] = w


def pair_products(t1: Float32Array, t2: Float32Array, w3: Float32Array,
                  cmin: Float32Array) -> Float32Array:
    """w (T,) float32 from the two tanh terms, the distance term and min cos theta (t1 is
    overwritten and returned)."""
    _pair_products(t1, t2, w3, cmin)
    return t1


@njit
def _pairwise_sum(w: Float32Array, a: int, n: int) -> float:
    """numpy's pairwise sum (``pairwise_sum_DOUBLE``, what ``np.add.reduce`` runs on a
    contiguous float64 run) of the n float32 values from w[a] promoted to float64: under 8
    left to right from -0.0; up to 128 eight running sums of every eighth value, combined
    ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7)), the rest added left to right; above,
    the two halves (the first a multiple of 8 long) summed so and added."""
    if n < 8:
        res = -0.0  # numpy's start: -0.0 + x is x for every x, -0.0 included
        for i in range(n):
            res += np.float64(w[a + i])
        return res
    if n <= 128:
        r0, r1 = np.float64(w[a]), np.float64(w[a + 1])
        r2, r3 = np.float64(w[a + 2]), np.float64(w[a + 3])
        r4, r5 = np.float64(w[a + 4]), np.float64(w[a + 5])
        r6, r7 = np.float64(w[a + 6]), np.float64(w[a + 7])
        i = 8
        while i < n - (n % 8):
            r0 += np.float64(w[a + i])
            r1 += np.float64(w[a + i + 1])
            r2 += np.float64(w[a + i + 2])
            r3 += np.float64(w[a + i + 3])
            r4 += np.float64(w[a + i + 4])
            r5 += np.float64(w[a + i + 5])
            r6 += np.float64(w[a + i + 6])
            r7 += np.float64(w[a + i + 7])
            i += 8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while i < n:
            res += np.float64(w[a + i])
            i += 1
        return res
    n2 = n // 2
    n2 -= n2 % 8
    return _pairwise_sum(w, a, n2) + _pairwise_sum(w, a + n2, n - n2)


@njit
def _slot_sums(w: Float32Array, n_slots: IntArray, out: FloatArray) -> None:
    """out[i] = the sum of point i's n_slots[i] weights (float64), as ``np.add.reduceat``
    sums a run: its first value, plus the pairwise sum of the others when there are any
    (points without slots are left as they are)."""
    k = 0
    for i in range(n_slots.shape[0]):
        m = n_slots[i]
        if m == 0:
            continue
        first = np.float64(w[k])
        out[i] = first if m == 1 else first + _pairwise_sum(w, k + 1, m - 1)
        k += m


def slot_sums(w: Float32Array, n_slots: _AnyInt) -> FloatArray:
    """(p,) float64 per point the sum of its n_slots weights of w (T,) float32, in order (0
    where it has none): ``np.add.reduceat(w.astype(float64), starts)`` on the points with
    slots, bit for bit."""
    out = np.zeros(n_slots.shape[0], dtype=np.float64)
    _slot_sums(kernel_ready(w, np.float32), _arg(n_slots, np.int64), out)
    return out


__all__ = ["pair_inputs", "pair_products", "slot_inputs", "slot_sums"]
