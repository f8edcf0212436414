"""Preparation for the planner's outer loop (paper section 3, "preliminary preparation").

``prepare`` builds what every round uses once: surface samples, the safe space (clearance field),
the candidate viewpoints V_candi, visibility and the ReconState, the search radii of the scene
size, ``c_ref`` (the normalisation of the contribution c in the search score: the median, over
``SearchParams.c_ref_samples`` candidates drawn with the plan's seed, of the best c in the fresh
scene; with no view committed c = k7 * U, so c_ref is about k7 times the points a typical
viewpoint sees) and the PathSearch. ``safe_start`` checks a vehicle's launch point and column.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import SceneError
from planner.params import PlannerParams
from planner.scene.scene import Scene
from planner.search.hybrid_astar import PathSearch

log = logging.getLogger(__name__)



@dataclass
class Prepared:
    scene: Scene
    params: PlannerParams
    samples: Any
    space: Any
    candidates: FloatArray
    camera: Any
    visibility: Any
    recon: Any
    search: PathSearch
    c_ref: float

    @property
    def n_samples(self) -> int:
        return int(np.asarray(self.samples.points).shape[0])


def build_recon(scene: Scene, params: PlannerParams) -> tuple[Any, Any, Any, Any]:
    """(samples, camera, visibility, recon) of a scene: also used by planner.yardstick.evaluate."""
    from planner.recon.camera import Camera
    from planner.recon.reconstructability import ReconState
    from planner.recon.visibility import Visibility
    from planner.scene.sampling import sample_surface

    samples = sample_surface(scene, params.sampling)
    if np.asarray(samples.points).shape[0] == 0:
        raise SceneError(f"scene {scene.name!r} has no surface to capture")
    camera = Camera(params.camera)
    vis = Visibility(scene.mesh, samples, camera, workers=params.search.workers,
                     max_incidence_deg=params.recon.count_max_incidence_deg,
                     max_distance_m=params.recon.count_max_distance_m)
    recon = ReconState(samples, camera, vis, params.recon)
    return samples, camera, vis, recon


_SPACES: OrderedDict[tuple[str, str, str], Any] = OrderedDict()
_SPACES_MAX = 2


def safe_space(scene: Scene, params: PlannerParams) -> Any:
    """planner.scene.space.SafeSpace of a scene, cached per process (it is immutable and depends
    only
    on the mesh and ``params.sampling``; the two most recent are kept)."""
    from planner.scene.space import SafeSpace

    key = (scene.sha256, scene.name, params.sampling.model_dump_json())
    hit = _SPACES.get(key)
    if hit is not None:
        _SPACES.move_to_end(key)
        return hit
    space = SafeSpace(scene, params)
    _SPACES[key] = space
    while len(_SPACES) > _SPACES_MAX:
        _SPACES.popitem(last=False)
    return space


def prepare(scene: Scene, params: PlannerParams) -> Prepared:
    """Everything the rounds need (see the module docstring). Raises SceneError when the scene
    has no safe candidate viewpoint."""
    from planner.recon.candidates import candidate_viewpoints, search_radii

    samples, camera, vis, recon = build_recon(scene, params)
    space = safe_space(scene, params)
    cands = np.asarray(candidate_viewpoints(scene, space, params), dtype=np.float64)
    if cands.ndim != 2 or len(cands) == 0:
        raise SceneError(f"scene {scene.name!r}: no safe candidate viewpoint (every lattice point "
                         f"is within d_clear = {params.safety.d_clear_m:g} m of the mesh or "
                         "outside the flight volume)")
    d_ext, r_neib = search_radii(scene, params)
    rng = np.random.default_rng(params.seed)
    pick = rng.choice(len(cands), size=min(len(cands), params.search.c_ref_samples),
                      replace=False)
    vis.prefetch(cands[pick])  # one batch (the sets one view_set call each gives)
    best = np.array([float(np.max(recon.query(cands[i])[0])) for i in pick])
    best = best[best > 0]
    c_ref = float(np.median(best)) if len(best) else 1.0
    gsd_factor = params.search.capture_gain_gsd_factor
    if gsd_factor is not None and params.search.capture_gain_cap_h is not None:
        # the gain counts what a photo resolves at the target GSD (planner.recon.capture_gain)
        recon.set_gain_gsd_limit(gsd_factor * camera.d_max_m)
    yaw, pitch = camera.directions()
    search = PathSearch(cands, space.clearance_m, float(space.error_bound_m), recon, yaw, pitch,
                        params, d_ext, r_neib, c_ref)
    if params.search.roof_view_fraction is not None:
        from planner.recon.candidates import lattice_spacing_m
        from planner.search.roof_views import RoofViews

        sp = params.search
        search.roof = RoofViews(cands, samples.points, samples.normals,
                                sp.roof_view_fraction * camera.d_max_m, camera.tan_half_v,
                                sp.roof_normal_max_deg, lattice_spacing_m(scene, params),
                                sp.roof_view_k, r_neib)
    if params.search.view_attractor_k is not None:
        from planner.recon.candidates import lattice_spacing_m
        from planner.search.view_attractors import ViewAttractors

        # on the fresh state (nothing committed yet), the TSP baseline's selection and seed
        search.attract = ViewAttractors.select(
            cands, search.usable, recon, params.recon.target_fraction, params.seed,
            params.search.view_attractor_k, params.search.view_attractor_radius_factor * r_neib,
            0.5 * lattice_spacing_m(scene, params))
        log.info("view attractors: %d selected views", len(search.attract.cand))
    log.info("prepared %s: %d samples, %d candidates, d_ext %.1f m, r_neib %.1f m, c_ref %.1f",
             scene.name, len(samples.points), len(cands), d_ext, r_neib, c_ref)
    return Prepared(scene, params, samples, space, cands, camera, vis, recon, search, c_ref)


def safe_start(prep: Prepared, launch: FloatArray, i: int,
               ids: list[str] | None = None) -> FloatArray:
    """Start point of vehicle i (at rest, ``start_alt_m + i * launch_stagger_m`` above its launch
    point), after checking the launch point and the column up to it. Raises SceneError."""
    sf = prep.params.safety
    name = ids if ids is not None else [f"uav{k + 1}" for k in range(len(launch))]
    vid = name[i]
    p = np.asarray(launch[i], dtype=np.float64)
    start = p + np.array([0.0, 0.0, sf.start_alt_m + i * sf.launch_stagger_m])
    b = prep.scene.bounds_m
    probe = p + np.array([0.0, 0.0, 0.5])
    if bool(np.asarray(prep.space.inside(probe[None, :]))[0]):
        raise SceneError(f"launch point of {vid} ({p[0]:.1f}, {p[1]:.1f}, {p[2]:.1f}) is inside "
                         "a building")
    if p[2] < prep.scene.ground_z_m - 1.0 or p[2] > b[1, 2]:
        raise SceneError(f"launch point of {vid} is not on the ground (z = {p[2]:.1f} m, "
                         f"ground at {prep.scene.ground_z_m:.1f} m)")
    z0 = p[2] + sf.d_clear_m + float(prep.space.error_bound_m) + 0.5
    zs = np.linspace(min(z0, start[2]), start[2], 24)
    col = np.column_stack([np.full(24, p[0]), np.full(24, p[1]), zs])
    clr = np.asarray(prep.space.clearance_m(col)) - float(prep.space.error_bound_m)
    if float(clr.min()) < sf.d_clear_m:
        raise SceneError(f"no safe start for {vid}: the column above its launch point comes "
                         f"within {max(float(clr.min()), 0.0):.1f} m of the mesh "
                         f"(d_clear {sf.d_clear_m:g} m)")
    for j in range(i):
        dxy = float(np.linalg.norm(launch[j, :2] - p[:2]))
        if dxy < sf.d_safe_m + 1.0:
            raise SceneError(f"launch points of {name[j]} and {vid} are {dxy:.1f} m apart; they "
                             f"must be at least d_safe + 1 = {sf.d_safe_m + 1:g} m apart")
    return start
