"""The camera's image-rectangle tests compiled (numba): ``fov_one`` (``Camera.in_fov``: one
direction, float64 points) and ``fov_all32`` (``Camera.in_fov_offsets_all`` on float32 offsets:
every direction of the set). Each numpy form is about ten calls on arrays of the view set's
points (a few hundred to a few thousand), called ~10000 times a plan; here one loop.

**The same bits as the numpy forms** (``Camera.reference_in_fov``,
``Camera.reference_in_fov_offsets_all``, which stay), by the same IEEE operations in the same
order: the offsets ``d = pts - pos``; each camera coordinate ``(d0 v0 + d1 v1) + d2 v2`` (float64);
on float32 offsets ``hf = sy ox + cy oy``, ``x = cy ox - sy oy``, ``z = cp hf + sp oz``,
``y = cp oz - sp hf`` in float32 with the sines and cosines rounded to float32 as numpy's
``astype`` rounds them, and the half-angle tangents rounded to float32 as numpy rounds a Python
float against a float32 array; the test ``z > 0 and |x| <= z tan_h and |y| <= z tan_v``.
No fast-math (planner.search.jit). Tested byte for byte on random points, directions and
offsets (tests/test_compiled_fov.py).
"""

from __future__ import annotations

import numpy as np

from planner.arrays import BoolArray, Float32Array, FloatArray
from planner.search.jit import kernel_array, kernel_ready, njit

_FLOAT32 = np.dtype(np.float32)


@njit
def _fov_one(pts: FloatArray, p: FloatArray, fwd: FloatArray, right: FloatArray,
             up: FloatArray, tan_h: float, tan_v: float, out: BoolArray) -> None:
    for i in range(pts.shape[0]):
        d0, d1, d2 = pts[i, 0] - p[0], pts[i, 1] - p[1], pts[i, 2] - p[2]
        z = d0 * fwd[0] + d1 * fwd[1] + d2 * fwd[2]
        x = d0 * right[0] + d1 * right[1] + d2 * right[2]
        y = d0 * up[0] + d1 * up[1] + d2 * up[2]
        out[i] = (z > 0) and (abs(x) <= z * tan_h) and (abs(y) <= z * tan_v)


def fov_one(pts: FloatArray, p: FloatArray, fwd: FloatArray, right: FloatArray,
            up: FloatArray, tan_h: float, tan_v: float) -> BoolArray:
    """(n,) bool: the points pts (n, 3) float64 inside the image rectangle of a camera at p (3,)
    with the basis rows fwd, right, up (3,) and half-angle tangents tan_h, tan_v."""
    out = np.empty(pts.shape[0], dtype=np.bool_)
    # every array C-contiguous, aligned and writeable (a copy of the read-only cached basis):
    # one compiled specialisation (planner.search.jit.kernel_array)
    _fov_one(kernel_array(pts), kernel_array(p), kernel_array(fwd), kernel_array(right),
             kernel_array(up), float(tan_h), float(tan_v), out)
    return out


@njit
def _fov_all32(off: Float32Array, sy: Float32Array, cy: Float32Array, sp: Float32Array,
               cp: Float32Array, tan_h: np.float32, tan_v: np.float32, out: BoolArray) -> None:
    n = off.shape[0]
    n_pitch = sp.shape[0]
    hf = np.empty(n, dtype=np.float32)
    xs = np.empty(n, dtype=np.float32)
    zero = np.float32(0.0)
    for j in range(sy.shape[0]):
        for i in range(n):
            hf[i] = sy[j] * off[i, 0] + cy[j] * off[i, 1]
            xs[i] = cy[j] * off[i, 0] - sy[j] * off[i, 1]
        for q in range(n_pitch):
            row = j * n_pitch + q
            for i in range(n):
                z = cp[q] * hf[i] + sp[q] * off[i, 2]
                y = cp[q] * off[i, 2] - sp[q] * hf[i]
                out[row, i] = (z > zero) and (abs(xs[i]) <= z * tan_h) and (
                    abs(y) <= z * tan_v)


def fov_all32(off: Float32Array, sin_yaw: FloatArray, cos_yaw: FloatArray,
              sin_pitch: FloatArray, cos_pitch: FloatArray, tan_h: float,
              tan_v: float) -> BoolArray:
    """(n_yaw * n_pitch, n) bool, direction k = i_yaw * n_pitch + i_pitch: the float32 offsets
    off (n, 3) (point - camera) inside the image rectangle of each direction."""
    out = np.empty((sin_yaw.size * sin_pitch.size, off.shape[0]), dtype=np.bool_)
    _fov_all32(kernel_ready(off, _FLOAT32), sin_yaw.astype(np.float32),
               cos_yaw.astype(np.float32), sin_pitch.astype(np.float32),
               cos_pitch.astype(np.float32), np.float32(tan_h), np.float32(tan_v), out)
    return out


__all__ = ["fov_all32", "fov_one"]
