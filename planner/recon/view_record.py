"""The records of views (planner.recon.reconstructability.ReconState): what a committed view did
(``_ViewRecord``, for rollback and ``view_contribution``) and a view's per-point terms before
it is committed (``ViewTerms``, for custom scores).
"""

from __future__ import annotations

from dataclasses import dataclass

from planner.arrays import BoolArray, Float32Array, FloatArray, Int32Array, IntArray


# ----------------------------------------------------------------------------- state
@dataclass
class _ViewRecord:
    """A committed view and what it did (for rollback and ``view_contribution``)."""

    pos_enu: FloatArray
    yaw_rad: float
    pitch_rad: float
    points: IntArray  # (p,) sample indices the view sees
    slots: Int32Array  # (p,) slot of the view in each point's list, -1 if not stored
    n_paired: Int32Array  # (p,) stored observations it was paired with
    u: Float32Array  # (p, 3) unit s -> v
    d: Float32Array  # (p,) |v - s|
    cos_t: Float32Array  # (p,) cos incidence
    h_before: FloatArray  # (p,) h before the commit
    dh: FloatArray  # (p,) h increase (= the view's h0 at commit time)
    n_new: int  # U of eq. 15: points no view had seen before


@dataclass(frozen=True)
class ViewTerms:
    """Per-point terms of a (not committed) view at one position, for custom scores.

    indices: (p,) samples passing the direction-independent tests; delta_h: (p,) increase of h
    if the view were committed (it does not depend on the direction); h: (p,) current h;
    is_new: (p,) bool, no view has seen the point yet; fov: (k, p) bool, inside the image for
    each direction of ``camera.directions()``.
    """

    indices: IntArray
    delta_h: FloatArray
    h: FloatArray
    is_new: BoolArray
    fov: BoolArray


__all__ = ["ViewTerms"]
