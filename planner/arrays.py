"""The array type aliases of reconfleet, one place for every layer (planner, fleet, daemon).

Shapes are not part of the type: each function documents its array contract in its docstring
(e.g. ``pos_enu: (n, 3) float64, metres``), as trimesh does.
"""

from __future__ import annotations

from typing import TypeAlias

import numpy as np
from numpy.typing import NDArray

FloatArray: TypeAlias = NDArray[np.float64]
"""float64 array: positions (m), times (s), angles (rad), scores."""
Float32Array: TypeAlias = NDArray[np.float32]
"""float32 array: compact per-observation tables (visibility, reconstruction)."""
FloatingArray: TypeAlias = NDArray[np.floating]
"""any-precision float array (inputs accepted as float32 or float64)."""
IntArray: TypeAlias = NDArray[np.int64]
"""int64 array: indices and counts."""
Int32Array: TypeAlias = NDArray[np.int32]
"""int32 array: compact index tables."""
BoolArray: TypeAlias = NDArray[np.bool_]
"""boolean mask."""



def row_norms(x: NDArray[np.floating], axis: int = -1) -> NDArray[np.floating]:
    """Euclidean norms along ``axis`` of a real float array: what ``np.linalg.norm(x, axis=axis)``
    computes (``sqrt(add.reduce(x * x, axis))``, the same values bit for bit), without its
    argument handling, which costs more than the sum on the planner's small arrays."""
    return np.sqrt(np.add.reduce(x * x, axis=axis))


__all__ = ["BoolArray", "Float32Array", "FloatArray", "FloatingArray", "Int32Array", "IntArray",
           "row_norms"]
