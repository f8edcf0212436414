"""Guaranteed bounding boxes of quintic segments (planner.search.kernels' layout: coeffs (n, 3, 6)
power basis in local time tau in [0, T], T (n,) seconds), for the safety check's screen of far
vehicles (``Timeline.box_between``): a polynomial on [0, 1] lies in the convex hull of its
Bernstein control points, so their box holds the whole segment.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import FloatArray

# power basis (tau^j on [0, T], scaled to s = tau / T) -> Bernstein basis of degree 5:
# b_i = sum_{j <= i} C(i, j) / C(5, j) a_j
_TO_BERNSTEIN = np.array([[math.comb(i, j) / math.comb(5, j) if j <= i else 0.0
                           for j in range(6)] for i in range(6)])


def segment_boxes(coeffs: FloatArray, T_s: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Per-segment bounding boxes from the Bernstein control points (convex hull property):
    coeffs (n, 3, 6), T (n,) -> lo (n, 3), hi (n, 3), metres. ``reference_segment_boxes``
    samples the curves instead (tests: the sampled box lies inside this one)."""
    T = np.asarray(T_s, dtype=np.float64)
    scaled = np.asarray(coeffs, dtype=np.float64) * (T[:, None, None] ** np.arange(6))
    ctrl = scaled @ _TO_BERNSTEIN.T  # (n, 3, 6) control points per axis
    return ctrl.min(axis=-1), ctrl.max(axis=-1)


def reference_segment_boxes(coeffs: FloatArray, T_s: FloatArray, n_samples: int = 2001
                            ) -> tuple[FloatArray, FloatArray]:
    """Boxes of densely sampled segments (the obvious version of ``segment_boxes``)."""
    T = np.asarray(T_s, dtype=np.float64)
    tau = np.linspace(0.0, 1.0, n_samples)[None, :] * T[:, None]  # (n, m)
    c = np.asarray(coeffs, dtype=np.float64)
    pts = sum(c[:, None, :, j] * tau[:, :, None] ** j for j in range(6))  # (n, m, 3)
    return np.asarray(pts).min(axis=1), np.asarray(pts).max(axis=1)


def speed_bounds(coeffs: FloatArray, T_s: FloatArray) -> FloatArray:
    """(n,) m/s: a bound on each segment's speed over [0, T] (coeffs (n, 3, 6), T (n,) s). The
    velocity d/dtau of a degree-5 Bernstein curve with control points P_0..P_5 (s = tau / T) is
    the degree-4 Bernstein curve with control points 5 (P_{i+1} - P_i) / T, so it lies in their
    convex hull, and its norm (convex) never exceeds the largest of their norms."""
    T = np.asarray(T_s, dtype=np.float64)
    scaled = np.asarray(coeffs, dtype=np.float64) * (T[:, None, None] ** np.arange(6))
    ctrl = scaled @ _TO_BERNSTEIN.T  # (n, 3, 6)
    dv = 5.0 * np.diff(ctrl, axis=-1)  # (n, 3, 5): T times the velocity's control points
    norm = np.sqrt((dv * dv).sum(axis=1)).max(axis=1)
    return np.asarray(norm / np.maximum(T, 1e-12))


__all__ = ["reference_segment_boxes", "segment_boxes", "speed_bounds"]
