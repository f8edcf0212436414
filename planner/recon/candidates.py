"""Candidate viewpoints V_candi (paper 3, "preliminary preparation") on a lattice in safe space.

- search radii (paper 4.2.3): a large scene (``Scene.is_large``: footprint above
  ``RlmParams.large_scene_area_m2``) uses d_ext = 10 m and r_neib = 7 m, a small one 7 m and 5 m
  (``SearchParams``);
- lattice: a regular cubic lattice ``spacing_factor * r_neib`` apart (default 0.8 r_neib, so a
  ball of radius r_neib around any v_ext holds about eight candidates) over the flight volume
  (``planner.scene.space.flight_volume_m``: footprint + ``footprint_margin_m``, from ``min_alt_m``
  above
  the ground to ``max_alt_above_top_m`` above the highest point), centred on the footprint
  horizontally, its lowest layer at exactly ``min_alt_m`` above the ground;
- a lattice point is kept when its fast clearance is at least d_clear + the field's error bound
  (so the true clearance is at least d_clear), it is not inside solid (``SafeSpace.inside``) and
  it lies inside the geofence polygon, when one is given (``matplotlib.path.Path``, boundary
  points count as inside up to 1e-9 m).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import BoolArray, FloatArray
from planner.errors import SceneError
from planner.params import PlannerParams
from planner.scene.scene import Scene
from planner.scene.space import SafeSpace, flight_volume_m


def search_radii(scene: Scene, params: PlannerParams) -> tuple[float, float]:
    """(d_ext_m, r_neib_m) of the hybrid-A* extension, by the small/large scene rule."""
    s = params.search
    if scene.is_large(params):
        return s.d_ext_large_m, s.r_neib_large_m
    return s.d_ext_small_m, s.r_neib_small_m


def lattice_spacing_m(scene: Scene, params: PlannerParams) -> float:
    """Spacing of the candidate lattice: spacing_factor * r_neib."""
    return params.sampling.spacing_factor * search_radii(scene, params)[1]


def _axis(lo: float, hi: float, step: float, centred: bool) -> FloatArray:
    n = int(np.floor((hi - lo) / step + 1e-9)) + 1
    start = lo + ((hi - lo) - (n - 1) * step) / 2.0 if centred else lo
    return np.asarray(start + step * np.arange(n), dtype=np.float64)


def lattice_points(scene: Scene, params: PlannerParams) -> FloatArray:
    """(m, 3) every lattice point of the flight volume, before any filtering."""
    vol = flight_volume_m(scene, params)
    step = lattice_spacing_m(scene, params)
    xs, ys, zs = (_axis(vol[0, k], vol[1, k], step, centred=k < 2) for k in range(3))
    gx, gy, gz = np.meshgrid(xs, ys, zs, indexing="ij")
    return np.column_stack([gx.ravel(), gy.ravel(), gz.ravel()]).astype(np.float64)


def in_geofence(points_xy: ArrayLike, geofence_enu: ArrayLike) -> BoolArray:
    """(n,) bool: points (n, 2+) horizontally inside the polygon geofence_enu (k, 2), k >= 3."""
    fence = np.asarray(geofence_enu, dtype=np.float64)
    if fence.ndim != 2 or fence.shape[1] != 2 or len(fence) < 3:
        raise SceneError(f"geofence: expected a (k, 2) polygon with k >= 3, got {fence.shape}")
    if not np.isfinite(fence).all():
        raise SceneError("geofence: NaN or infinite vertex")
    pts = np.asarray(points_xy, dtype=np.float64)[:, :2]
    # imported here: 0.1 s of CPU that a plan without a geofence need not pay
    from matplotlib.path import Path as MplPath

    path = MplPath(fence, closed=False)
    # the sign of radius matters with the orientation of the polygon: test both, keep either
    inside = path.contains_points(pts, radius=1e-9) | path.contains_points(pts, radius=-1e-9)
    return np.asarray(inside, dtype=bool)


def candidate_viewpoints(scene: Scene, space: SafeSpace, params: PlannerParams,
                         geofence_enu: ArrayLike | None = None) -> FloatArray:
    """(m, 3) candidate viewpoints, metres ENU (see the module docstring). May be empty."""
    pts = lattice_points(scene, params)
    if geofence_enu is not None:
        pts = pts[in_geofence(pts, geofence_enu)]
    clear = space.clearance_m(pts) >= params.safety.d_clear_m + space.error_bound_m
    pts = pts[clear]
    if len(pts):
        pts = pts[~space.inside(pts)]
    return pts
