"""A read-only look at what ``planner.recon.reconstructability.ReconState`` stores per sample
point (``ReconState.stored_observations``), for passes outside the state that evaluate the pair
terms of eq. 1-4 themselves (planner.mission.reaim_gains).

Array contracts (n sample points, m = ``ReconParams.max_obs_per_point`` slots per point):
``h`` (n,) float64, the additive heuristic h (eq. 5); ``n_seen`` (n,) int32, the committed views
that see each point; ``n_stored`` (n,) int32, how many of them are stored in the point's slots
(slots 0 .. n_stored - 1 are filled; ``min(n_stored, m)`` is the count to read);
``obs_u`` (n, m, 3) float32 unit vectors point -> view, ENU; ``obs_d`` (n, m) float32 distances,
metres; ``obs_cos`` (n, m) float32 cos of the incidence angle. The arrays are views of the
state's own, not copies: they follow later commits and rollbacks of the same state (not its
``copy``) and cannot be written through.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, TypeVar

from numpy.typing import NDArray

from planner.arrays import Float32Array, FloatArray, Int32Array

_A = TypeVar("_A", bound=NDArray[Any])


def _read_only(a: _A) -> _A:
    """A view of ``a`` that cannot be written through (``a`` itself stays writeable)."""
    v = a.view()
    v.setflags(write=False)
    return v


@dataclass(frozen=True)
class StoredObservations:
    """Read-only views of a ``ReconState``'s per-point h, view counts and stored observations
    (the array contracts are in the module docstring)."""

    h: FloatArray
    n_seen: Int32Array
    n_stored: Int32Array
    obs_u: Float32Array
    obs_d: Float32Array
    obs_cos: Float32Array

    @classmethod
    def of(cls, h: FloatArray, n_seen: Int32Array, n_stored: Int32Array, obs_u: Float32Array,
           obs_d: Float32Array, obs_cos: Float32Array) -> StoredObservations:
        """Read-only views of the given arrays (checked against the contracts)."""
        n = h.shape[0]
        if (h.shape != (n,) or n_seen.shape != (n,) or n_stored.shape != (n,)
                or obs_u.ndim != 3 or obs_u.shape[0] != n or obs_u.shape[2] != 3
                or obs_d.shape != obs_u.shape[:2] or obs_cos.shape != obs_u.shape[:2]):
            raise ValueError("stored observations: shapes disagree with (n,), (n, m, 3), (n, m)")
        return cls(_read_only(h), _read_only(n_seen), _read_only(n_stored), _read_only(obs_u),
                   _read_only(obs_d), _read_only(obs_cos))


__all__ = ["StoredObservations"]
