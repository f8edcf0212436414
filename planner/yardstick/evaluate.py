"""Metrics and validity of a Plan, recomputed from the plan itself (``reconfleet evaluate``).

``evaluate_plan(plan)`` rebuilds the plan's scene (built-in name or mesh path, checked against
the recorded sha256), its clearance field and a fresh ReconState, commits every capture and
recomputes: n_views, total_length_m, total_energy (sum of J / J_ref, planner.traj.trajectory),
max_time_s, coverage (fraction of surface points with h' >= good_h) and mean_h (mean h'),
min_separation_m (every pair over the whole mission; a vehicle whose trajectory has ended holds
its end point), min_clearance_m (fast clearance minus its error bound, planner.mission.separation),
max_speed_mps, max_accel_mps2, max_yaw_rate_dps; planning_time_s is the figure the planner
recorded. ``valid`` is False, with ``reasons``, when the plan breaks d_safe, d_clear, a vehicle
limit, passes within d_safe of another vehicle's launch column, does not start and end at rest
above its launch point, has a capture off its trajectory, or has two captures of one vehicle
closer in time than the camera's shortest interval (``search.min_capture_interval_s``: a real
camera would miss the second photo, so the plan would claim coverage it cannot deliver).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlannerError
from planner.io.planfile import Plan
from planner.params import GeoOrigin, PlannerParams
from planner.scene.scene import Scene

ClearanceFn = Callable[[FloatArray], FloatArray]

METRIC_KEYS = ("n_views", "total_length_m", "total_energy", "max_time_s", "coverage", "mean_h",
               "min_separation_m", "min_clearance_m", "max_speed_mps", "max_accel_mps2",
               "max_yaw_rate_dps", "planning_time_s")


def plan_params(plan: Plan) -> PlannerParams:
    """The PlannerParams recorded in a plan (PlanFileError when they are not valid)."""
    return plan.planner_params()


def scene_reload_args(scene: Scene) -> dict[str, Any]:
    """What a plan records so that ``scene_of_plan`` reloads a mesh file in the same frame: the
    origin and ground height as given to ``load_scene`` (before any shift it applied), and the
    ground height after loading (ENU), and for outside tools the transform from the mesh file's
    coordinates to the plan's ENU frame (planner.scene.mesh_io.file_to_enu; planner.io.planfile)."""
    from planner.scene.mesh_io import file_to_enu

    lo = scene.load_origin
    return {"scene_ground_z_m": scene.ground_z_m,
            "scene_load_origin": lo.model_dump() if lo is not None else None,
            "scene_load_ground_z_m": scene.load_ground_z_m,
            "scene_offset_enu_m": [float(v) for v in scene.offset_enu_m],
            "scene_file_to_enu": file_to_enu(scene).tolist()}


def scene_of_plan(plan: Plan, params: PlannerParams) -> Scene:
    """Rebuild the plan's scene and check its sha256. Raises PlannerError (MeshError naming
    every place tried when the mesh file is missing, planner.io.scene_ref)."""
    from planner.scene.builtin import SCENE_NAMES, build_scene

    if plan.scene_path:
        from planner.errors import MeshError
        from planner.scene.mesh_io import load_scene

        if not Path(plan.scene_path).is_file():
            looked = plan.scene_looked or (plan.scene_path,)
            raise MeshError(plan.scene_path, "the plan's mesh file is not found; looked at "
                            + ", ".join(looked) + (f" (plan {plan.path})" if plan.path else ""))

        derived = plan.params.get("derived", {})
        lo = derived.get("scene_load_origin")
        origin = GeoOrigin.model_validate(lo) if lo else plan.origin
        scene = load_scene(plan.scene_path, origin, derived.get("scene_load_ground_z_m"),
                           params.scene_limits)
    elif plan.scene_name in SCENE_NAMES:
        scene = build_scene(plan.scene_name, plan.origin)
    else:
        raise PlannerError(f"the plan's scene {plan.scene_name!r} is neither a built-in scene nor "
                           "a mesh path")
    if plan.scene_sha256 and scene.sha256 != plan.scene_sha256:
        raise PlannerError(f"scene {plan.scene_path or plan.scene_name} has changed since the "
                           f"plan was made (sha256 {scene.sha256[:12]} != "
                           f"{plan.scene_sha256[:12]})")
    return scene


def _column_distance(plan: Plan, params: PlannerParams) -> tuple[float, list[str]]:
    """Nearest approach of a vehicle to another vehicle's launch column (ground to start)."""
    sf = params.safety
    best, why = math.inf, []
    for a in plan.vehicles:
        _, pos = a.trajectory.sample(0.1)
        for b in plan.vehicles:
            if b is a:
                continue
            top = float(b.trajectory.position(0.0)[2])
            dxy = np.linalg.norm(pos[:, :2] - np.asarray(b.launch_enu)[:2], axis=1)
            dz = np.maximum(0.0, pos[:, 2] - top)
            d = float(np.min(np.hypot(dxy, dz)))
            best = min(best, d)
            if d < sf.d_safe_m:
                why.append(f"{a.id} passes {d:.2f} m from {b.id}'s launch column "
                           f"(d_safe {sf.d_safe_m:g} m)")
    return best, why


def check_plan(plan: Plan, params: PlannerParams, clearance_fn: ClearanceFn | None,
               error_bound_m: float) -> list[str]:
    """Reasons the plan is invalid (empty: valid). See the module docstring. clearance_fn None
    (no scene at hand): every check but the clearance from the mesh."""
    return _measure(plan, params, clearance_fn, error_bound_m)[1]


def measure_plan(plan: Plan, params: PlannerParams, clearance_fn: ClearanceFn | None,
                 error_bound_m: float) -> tuple[dict[str, float | None], list[str]]:
    """(the validity figures, the reasons the plan is invalid): ``check_plan``'s reasons with
    the figures ``plan_metrics`` reports, computed once for both (pass it as ``measured``)."""
    return _measure(plan, params, clearance_fn, error_bound_m)


def _measure(plan: Plan, params: PlannerParams, clearance_fn: ClearanceFn | None,
             error_bound_m: float) -> tuple[dict[str, float | None], list[str]]:
    from planner.mission.separation import min_clearance, min_separation

    sf = params.safety
    reasons: list[str] = []
    m: dict[str, float | None] = {}
    vs = plan.vehicles
    sep = math.inf
    for i in range(len(vs)):
        for j in range(i + 1, len(vs)):
            d, t = min_separation(vs[i].trajectory, vs[j].trajectory)
            sep = min(sep, float(d))
            if d < sf.d_safe_m:
                reasons.append(f"{vs[i].id} and {vs[j].id} come {d:.2f} m apart at t = {t:.1f} s "
                               f"(d_safe {sf.d_safe_m:g} m)")
    m["min_separation_m"] = sep if math.isfinite(sep) else None  # one vehicle: no pair
    col, why = _column_distance(plan, params) if len(vs) > 1 else (math.inf, [])
    m["min_column_distance_m"] = col if math.isfinite(col) else None
    reasons += why
    clr = math.inf
    for v in vs:
        if clearance_fn is not None:
            d, t = min_clearance(v.trajectory, clearance_fn, error_bound_m)
            clr = min(clr, float(d))
            if d < sf.d_clear_m:
                reasons.append(f"{v.id} comes {d:.2f} m from the mesh at t = {t:.1f} s "
                               f"(d_clear {sf.d_clear_m:g} m)")
        for p in v.trajectory.check_limits(params.limits):
            reasons.append(f"{v.id}: {p}")
        reasons += _rest_checks(v)
        reasons += capture_interval_problems(v, params.search.min_capture_interval_s)
    m["min_clearance_m"] = clr if math.isfinite(clr) else None
    return m, reasons


# capture times within this of the interval pass (float round-off of re-timed splines)
_INTERVAL_TOL_S = 1e-6


def capture_interval_problems(v: Any, interval_s: float) -> list[str]:
    """One reason per pair of time-consecutive captures of vehicle ``v`` (a VehiclePlan) that are
    closer than ``interval_s`` (the camera's shortest interval), naming both times."""
    t_s = sorted(float(c.t_s) for c in v.captures)
    return [f"{v.id}: captures at t = {a:.3f} s and t = {b:.3f} s are {b - a:.3f} s apart, less "
            f"than the camera's interval {interval_s:g} s (search.min_capture_interval_s)"
            for a, b in itertools.pairwise(t_s) if b - a < interval_s - _INTERVAL_TOL_S]


def _rest_checks(v: Any) -> list[str]:
    out = []
    tr = v.trajectory
    launch = np.asarray(v.launch_enu, dtype=np.float64)
    s, e = tr.state_at(tr.start_s), tr.end_state()
    for name, st in (("start", s), ("end", e)):
        if float(np.linalg.norm(st.vel_enu)) > 1e-3 or float(np.linalg.norm(st.acc_enu)) > 1e-3:
            out.append(f"{v.id}: not at rest at the {name}")
        if float(np.linalg.norm(st.pos_enu[:2] - launch[:2])) > 0.05 or st.pos_enu[2] <= launch[2]:
            out.append(f"{v.id}: the {name} is not above the launch point")
    for k, c in enumerate(v.captures):
        if not tr.start_s - 1e-6 <= c.t_s <= tr.duration_s + 1e-6:
            out.append(f"{v.id}: capture {k} at t = {c.t_s:.1f} s is outside the trajectory")
            continue
        off = float(np.linalg.norm(tr.position(c.t_s) - np.asarray(c.pos_enu)))
        dyaw = abs((float(tr.yaw(c.t_s)) - c.yaw_rad + math.pi) % (2 * math.pi) - math.pi)
        if off > 0.05 or dyaw > math.radians(1.0):
            out.append(f"{v.id}: capture {k} is {off:.2f} m / {math.degrees(dyaw):.1f} deg off "
                       "its trajectory")
    return out


def plan_metrics(plan: Plan, params: PlannerParams, clearance_fn: ClearanceFn,
                 error_bound_m: float, recon: Any | None = None,
                 measured: tuple[dict[str, float | None], list[str]] | None = None
                 ) -> dict[str, Any]:
    """The evaluate figures (METRIC_KEYS plus valid/reasons). recon: a ReconState holding
    exactly the plan's captures, or None to rebuild one from the plan's scene. measured:
    ``measure_plan`` of this very plan when the caller has it (it is not computed again)."""
    from planner.traj.trajectory import normalised_energy

    m, reasons = (measured if measured is not None
                  else _measure(plan, params, clearance_fn, error_bound_m))
    trs = [v.trajectory for v in plan.vehicles]
    out: dict[str, Any] = {
        "n_views": sum(len(v.captures) for v in plan.vehicles),
        "total_length_m": float(sum(t.length_m() for t in trs)),
        "total_energy": float(sum(normalised_energy(t, params.limits) for t in trs)),
        "total_jerk_energy_si": float(sum(t.jerk_energy() for t in trs)),
        "max_time_s": float(max(t.duration_s for t in trs)),
        "max_speed_mps": float(max(t.max_speed_mps() for t in trs)),
        "max_accel_mps2": float(max(t.max_accel_mps2() for t in trs)),
        "max_yaw_rate_dps": float(max(t.max_yaw_rate_dps() for t in trs)),
        **m,
    }
    if recon is not None:
        out["coverage"] = float(recon.coverage_fraction())
        out["mean_h"] = float(recon.mean_h_prime())
    out["planning_time_s"] = float(plan.metrics.get("planning_time_s", 0.0) or 0.0)
    out["valid"] = not reasons
    out["reasons"] = reasons
    return out


def evaluate_plan(plan: Plan, yardstick: bool = False) -> dict[str, Any]:
    """Recompute every metric of a plan from its scene and captures (see the module doc); with
    ``yardstick`` also the held-out coverage, re-timed J and energy in Wh
    (planner.yardstick.figures)."""
    from planner.mission.prep import build_recon, safe_space

    params = plan_params(plan)
    scene = scene_of_plan(plan, params)
    _, _, _, recon = build_recon(scene, params)
    for v in plan.vehicles:
        for c in v.captures:
            recon.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    space = safe_space(scene, params)
    out = plan_metrics(plan, params, space.clearance_m, float(space.error_bound_m), recon=recon)
    if yardstick:
        from planner.yardstick.figures import yardstick_figures

        out.update(yardstick_figures(plan, scene))
    return out
