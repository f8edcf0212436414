"""delta's range and incidence tests (1 and 2 of planner.recon.visibility) and its occlusion
rays' inputs compiled (numba): ``range_pairs``, the pairs of a group of positions and the
samples near their grid cell that are within d_max and face the position
(planner.recon.visible_pairs). The numpy form, ``reference_range_pairs``, builds (positions,
samples, 3) temporaries and takes two einsums and a nonzero over them: about two thirds of the
visibility prefetches' time in a town plan; here one loop without temporaries, in the order
``np.nonzero`` reads the mask (position-major).

**The same pairs in the same order as the numpy form**, by the same IEEE operations in the same
order: ``v = pos - s`` per axis (float64), ``d2 = (v0 v0 + v2 v2) + v1 v1`` and
``dot = (v0 n0 + v2 n2) + v1 n1`` (the order numpy's einsum sums a length-3 axis in, measured
on numpy 2.4 x86-64: its unrolled loop adds the first and third products first; left to right
differs in the last bit for about a fifth of the pairs, and so decided a pair at the range
boundary otherwise), the test ``d2 <= d2max and dot > cos_min sqrt(d2)``. No fast-math
(planner.search.jit). Tested pair for pair on random positions, samples on the range and
incidence boundaries, and empty inputs (tests/test_compiled_range.py).

``ray_inputs`` forms the occlusion test's rays of those pairs (test 3) as embree takes them:
the gathers of the positions and the ray end points and ``Occlusion.blocked``'s arithmetic, a
dozen numpy calls on arrays of thousands of rays, in one loop with the same bits
(``reference_ray_inputs``): ``v = t - o``, ``|v| = sqrt((v0 v0 + v1 v1) + v2 v2)`` (row_norms'
order), ``v / max(|v|, 1e-12)``, ``o - shift``, each rounded to float32 as ``astype`` rounds.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import Float32Array, FloatArray, IntArray, row_norms
from planner.search.jit import kernel_array, kernel_ready, njit

_INT64 = np.dtype(np.int64)


@njit
def _range_pairs(positions: FloatArray, rows: IntArray, points: FloatArray,
                 normals: FloatArray, near: IntArray, d2max: float, cos_min: float,
                 out_c: IntArray, out_s: IntArray) -> int:
    k = 0
    for a in range(rows.shape[0]):
        r = rows[a]
        p0, p1, p2 = positions[r, 0], positions[r, 1], positions[r, 2]
        for b in range(near.shape[0]):
            s = near[b]
            v0, v1, v2 = p0 - points[s, 0], p1 - points[s, 1], p2 - points[s, 2]
            d2 = (v0 * v0 + v2 * v2) + v1 * v1  # einsum's order (module docstring)
            if d2 <= d2max:
                dot = (v0 * normals[s, 0] + v2 * normals[s, 2]) + v1 * normals[s, 1]
                if dot > cos_min * math.sqrt(d2):
                    out_c[k] = r
                    out_s[k] = s
                    k += 1
    return k


def _read_only(x: IntArray) -> IntArray:
    """x as a read-only C-contiguous int64 array (a view where it is one already): the
    grid's remembered sample blocks are read-only, and numba compiles one specialisation per
    array type, so every call passes this one."""
    if type(x) is np.ndarray and x.dtype == _INT64 and x.flags.c_contiguous and (
            not x.flags.writeable):
        return x
    v = np.ascontiguousarray(x, dtype=_INT64).view()
    v.setflags(write=False)
    return v


def range_pairs(positions: FloatArray, rows: IntArray, points: FloatArray,
                normals: FloatArray, near: IntArray, d2max: float, cos_min: float
                ) -> tuple[IntArray, IntArray]:
    """The (position, sample) pairs within range and facing: positions (m, 3) float64 and the
    rows (g,) of them to test; points, normals (N, 3) float64 the samples and their unit
    outward normals, near (n,) the indices of those to test. -> (position rows (T,) int64,
    sample indices (T,) int64), position by position, each position's samples in the order
    of ``near``."""
    cap = rows.shape[0] * near.shape[0]
    out_c = np.empty(cap, dtype=np.int64)
    out_s = np.empty(cap, dtype=np.int64)
    k = _range_pairs(kernel_array(positions), kernel_ready(rows, _INT64), kernel_array(points),
                     kernel_array(normals), _read_only(near), float(d2max), float(cos_min),
                     out_c, out_s)
    return out_c[:k].copy(), out_s[:k].copy()


def reference_range_pairs(positions: FloatArray, rows: IntArray, points: FloatArray,
                          normals: FloatArray, near: IntArray, d2max: float, cos_min: float
                          ) -> tuple[IntArray, IntArray]:
    """``range_pairs`` in numpy (its twin, and the form it replaced in visible_pairs)."""
    pts = np.take(points, near, axis=0)
    nrm = np.take(normals, near, axis=0)
    vec = positions[rows][:, None, :] - pts[None, :, :]  # s -> v
    d2 = np.einsum("cnj,cnj->cn", vec, vec)
    dots = np.einsum("cnj,nj->cn", vec, nrm)
    ok = (d2 <= d2max) & (dots > cos_min * np.sqrt(d2))
    ci, si = np.nonzero(ok)
    return np.asarray(rows)[ci], np.asarray(near)[si]


@njit
def _ray_inputs(positions: FloatArray, cand: IntArray, targets: FloatArray, samp: IntArray,
                shift: FloatArray, org32: Float32Array, dir32: Float32Array,
                len32: Float32Array) -> None:
    for k in range(cand.shape[0]):
        c, s = cand[k], samp[k]
        o0, o1, o2 = positions[c, 0], positions[c, 1], positions[c, 2]
        v0, v1, v2 = targets[s, 0] - o0, targets[s, 1] - o1, targets[s, 2] - o2
        length = math.sqrt((v0 * v0 + v1 * v1) + v2 * v2)
        m = max(length, 1e-12)
        org32[k, 0] = o0 - shift[0]
        org32[k, 1] = o1 - shift[1]
        org32[k, 2] = o2 - shift[2]
        dir32[k, 0] = v0 / m
        dir32[k, 1] = v1 / m
        dir32[k, 2] = v2 / m
        len32[k] = length


def ray_inputs(positions: FloatArray, cand: IntArray, targets: FloatArray, samp: IntArray,
               shift: FloatArray) -> tuple[Float32Array, Float32Array, Float32Array]:
    """The occlusion rays of the pairs (cand, samp) (T,): from positions[cand] (metres) to
    targets[samp], as embree takes them: (origins - shift (T, 3), unit directions (T, 3),
    lengths (T,)), float32 (planner.recon.occlusion.Occlusion.blocked_pairs)."""
    n = cand.shape[0]
    org32 = np.empty((n, 3), dtype=np.float32)
    dir32 = np.empty((n, 3), dtype=np.float32)
    len32 = np.empty(n, dtype=np.float32)
    _ray_inputs(kernel_array(positions), kernel_ready(cand, _INT64), kernel_array(targets),
                kernel_ready(samp, _INT64), kernel_array(shift), org32, dir32, len32)
    return org32, dir32, len32


def reference_ray_inputs(positions: FloatArray, cand: IntArray, targets: FloatArray,
                         samp: IntArray, shift: FloatArray
                         ) -> tuple[Float32Array, Float32Array, Float32Array]:
    """``ray_inputs`` in numpy (its twin: the gathers and ``Occlusion.blocked``'s arithmetic)."""
    origins = np.take(positions, cand, axis=0)
    vec = np.take(targets, samp, axis=0) - origins
    length = row_norms(vec)
    dirs = vec / np.maximum(length, 1e-12)[:, None]
    return ((origins - shift).astype(np.float32), dirs.astype(np.float32),
            length.astype(np.float32))


__all__ = ["range_pairs", "ray_inputs", "reference_range_pairs", "reference_ray_inputs"]
