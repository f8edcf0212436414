"""The clearance field's trilinear look-up compiled (numba): ``trilinear_clearance``.

``SafeSpace.clearance_m`` (planner.scene.space) interpolates its float32 node field with
``scipy.ndimage.map_coordinates(field, g, order=1, mode="nearest", prefilter=False)`` at the
grid coordinates ``g = (p - origin) / voxel``. That numpy/scipy form (``reference_clearance_m``)
stays the reference twin; this kernel computes **the same bits** for points inside the grid by
the same IEEE operations in scipy's order (``NI_GeometricTransform`` and
``get_spline_interpolation_weights`` of scipy/ndimage/src, order 1):

- per axis, ``start = floor(cc)``, ``x = cc - floor(cc)``, weights ``w0 = 1 - x`` and
  ``w1 = 1 - w0`` (not ``x``: scipy makes the weights sum to 1 that way);
- the upper node of an axis whose ``start + 1`` is outside the grid (``cc`` on the last node) is
  scipy's border node, mirrored (``len - 2``, or 0 on an axis of one node), weight 0;
- the 8 corners in scipy's order (the last axis fastest), each the node value as a double times
  the axis weights in axis order, added to ``t = 0.0`` one by one;
- the result rounded to the field's dtype (scipy's output array has it: float32 for the scene's
  field), then widened to float64.

A batch with any point outside the grid is left to the numpy form (the kernel says so), which
takes its lower bound there. ``nogil`` as every kernel of planner.search.jit.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import FloatArray
from planner.search.jit import kernel_array, njit


@njit
def _corner_index(start: int, n: int) -> int:
    """The node index scipy reads for ``start + 1`` on an axis of n nodes (mirrored border)."""
    idx = start + 1
    if idx < n:
        return idx
    if n <= 1:
        return 0
    s2 = 2 * n - 2
    idx -= s2 * (idx // s2)
    if idx >= n:
        idx = s2 - idx
    return idx


@njit
def _trilinear(field: np.ndarray, pts: FloatArray, origin: FloatArray, voxel: float,
               out: FloatArray) -> bool:
    """out[i] = the interpolated field at pts[i] (n, 3), out of the field's dtype; False (out
    partly written) as soon as a point is outside the grid or not finite."""
    nx, ny, nz = field.shape
    hi0, hi1, hi2 = float(nx - 1), float(ny - 1), float(nz - 1)
    for i in range(pts.shape[0]):
        g0 = (pts[i, 0] - origin[0]) / voxel
        g1 = (pts[i, 1] - origin[1]) / voxel
        g2 = (pts[i, 2] - origin[2]) / voxel
        if not (g0 >= 0.0 and g0 <= hi0 and g1 >= 0.0 and g1 <= hi1
                and g2 >= 0.0 and g2 <= hi2):
            return False
        f0, f1, f2 = math.floor(g0), math.floor(g1), math.floor(g2)
        s0, s1, s2 = int(f0), int(f1), int(f2)
        a0 = 1.0 - (g0 - f0)
        a1 = 1.0 - (g1 - f1)
        a2 = 1.0 - (g2 - f2)
        b0, b1, b2 = 1.0 - a0, 1.0 - a1, 1.0 - a2
        e0, e1, e2 = _corner_index(s0, nx), _corner_index(s1, ny), _corner_index(s2, nz)
        t = 0.0
        for c0 in range(2):
            i0 = s0 if c0 == 0 else e0
            w0 = a0 if c0 == 0 else b0
            for c1 in range(2):
                i1 = s1 if c1 == 0 else e1
                w1 = a1 if c1 == 0 else b1
                for c2 in range(2):
                    i2 = s2 if c2 == 0 else e2
                    w2 = a2 if c2 == 0 else b2
                    coeff = float(field[i0, i1, i2])
                    coeff *= w0
                    coeff *= w1
                    coeff *= w2
                    t += coeff
        out[i] = t  # rounded to out's dtype, the field's (as scipy's output array)
    return True


def trilinear_clearance(field: np.ndarray, pts: FloatArray, origin_m: FloatArray,
                        voxel_m: float) -> FloatArray | None:
    """The field interpolated at pts (n, 3) metres ENU, as map_coordinates does it (module
    docstring); None if a point is outside the grid (the caller's numpy form handles it)."""
    out = np.empty(len(pts), dtype=field.dtype)
    if not _trilinear(field, kernel_array(pts), kernel_array(origin_m), float(voxel_m), out):
        return None
    return np.asarray(out, dtype=np.float64)


__all__ = ["trilinear_clearance"]
