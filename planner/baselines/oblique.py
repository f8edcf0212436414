"""The oblique photography baseline as users fly it (``reconfleet baseline oblique``; issue 13).

What DJI Pilot / Pix4Dcapture-style "oblique" missions do with a single-camera aircraft such as
the Phantom 4 RTK (the paper, section 4.4: five flights simulate a five-lens camera):

- **altitude from the target GSD**: the survey's GSD is ``gsd_fraction`` x the camera's
  ``target_gsd_m`` (the camera's d_max, ``CameraParams.d_max_m``, is where a pixel covers
  ``target_gsd_m`` and the heuristic's distance weight w3 = 1 - d / d_max falls to 0: a survey
  flown at d_max above the roofs counts nothing, so the survey aims finer; the fraction was
  chosen as the best of a sweep for the baseline, docs/benchmarks.md), i.e. the camera is
  ``gsd_fraction * d_max`` above the **roof level**: the
  area-weighted ``roof_quantile`` (median) height of the roof surfaces (building faces whose
  normal is within ``roof_max_tilt_deg`` of vertical). Clamped to clear every obstacle by
  d_clear: a line that would pass closer than d_clear (+ the clearance field's error bound +
  ``clear_margin_m``) to the mesh is raised, in ``raise_step_m`` steps, until it clears (a thin
  pole raises the lines near it, not the whole survey); ``survey_altitude_m`` is the GSD
  altitude, ``metrics.survey_altitude_max_m`` the highest line;
- **a double grid**: east-west lines flown three times (nadir, camera tilted
  ``tilt_deg`` facing north, facing south), north-south lines twice (facing east, west); the
  heading is the camera's direction for the whole pass (the aircraft flies sideways along its
  lines; one photo direction per pass, as a single-camera aircraft must);
- **overlap**: ``front_overlap`` (80 %) along the line and ``side_overlap`` (70 %) between
  lines, of the image footprint on the plane through the optical axis' target perpendicular to
  it (nadir: the ground footprint at the flight height; oblique: at the slant distance
  ``h / cos(tilt)``);
- **area**: the buildings' bounding box, widened by half the footprint along the lines and, for
  an oblique pass, by the horizontal look distance ``h tan(tilt)`` behind the camera (so the
  facades at the near edge are seen);
- **speed**: each line is flown rest to rest, no faster than the shot spacing allows with the
  camera's ``min_capture_interval_s`` (2 s) at the line's peak speed; photos at equal spacing.

The lines are cut into one piece per vehicle (``paper.split_legs``), climbed to straight up from
the start point (and descended to it at the end), and checked with the same validity check as
every plan (planner.yardstick.evaluate). A line or transit that would pass within the baselines'
separation (``paper.baseline_separation_m``) of another vehicle's launch column is raised over
it like over an obstacle (``clear_line_z`` with the columns as keep-outs; ``paper.finish_plan``).
"""

from __future__ import annotations

import itertools
import math
import time
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from planner.arrays import FloatArray
from planner.baselines.paper import Leg, baseline_separation_m, finish_plan, split_legs
from planner.io.planfile import Plan
from planner.params import PlannerParams
from planner.scene.scene import Scene
from planner.search.kernels import Keepout, column_distance

# a line is checked at points this far apart
_PROBE_STEP_M = 0.5


class ObliqueParams(BaseModel):
    """The survey pattern's settings (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    gsd_fraction: float = Field(0.3, gt=0, le=1.0, description="survey GSD / target_gsd_m")
    front_overlap: float = Field(0.8, ge=0, lt=1)
    side_overlap: float = Field(0.7, ge=0, lt=1)
    tilt_deg: float = Field(45.0, gt=0, lt=90, description="oblique camera, from nadir")
    roof_quantile: float = Field(0.5, ge=0, le=1, description="of the roof area, by height")
    roof_max_tilt_deg: float = Field(30.0, gt=0, lt=90, description="a roof face's slope")
    clear_margin_m: float = Field(0.5, ge=0, description="lines clear d_clear by this much")
    raise_step_m: float = Field(1.0, gt=0, description="a blocked line is raised in steps")


def roof_level_m(scene: Scene, op: ObliqueParams) -> float:
    """The area-weighted ``roof_quantile`` height of the scene's roof faces (ENU z, m); the
    ground height when the scene has no roof."""
    b = scene.buildings_mesh
    if len(b.faces) == 0:
        return float(scene.ground_z_m)
    nz = np.asarray(b.face_normals)[:, 2]
    roof = nz >= math.cos(math.radians(op.roof_max_tilt_deg))
    if not roof.any():
        return float(scene.ground_z_m)
    z = np.asarray(b.triangles_center)[roof, 2]
    w = np.asarray(b.area_faces)[roof]
    o = np.argsort(z)
    cum = np.cumsum(w[o]) / w.sum()
    return float(z[o][min(int(np.searchsorted(cum, op.roof_quantile)), len(o) - 1)])


def survey_altitude_m(scene: Scene, params: PlannerParams,
                      op: ObliqueParams | None = None) -> float:
    """The survey's GSD altitude (ENU z, m): roof level + gsd_fraction d_max."""
    op = op or ObliqueParams()
    return roof_level_m(scene, op) + op.gsd_fraction * params.camera.d_max_m


def clear_line_z(p0: FloatArray, p1: FloatArray, z: float, clearance: Any, error_bound_m: float,
                 params: PlannerParams, z_top: float, op: ObliqueParams,
                 keepouts: list[Keepout] | None = None) -> float:
    """The lowest z >= z (in ``raise_step_m`` steps) at which the horizontal line p0-p1 clears
    the mesh by d_clear + error bound + ``clear_margin_m`` (at most z_top + that clearance, where
    nothing is left to hit) and ``keepouts`` (the other vehicles' launch columns) by the
    baselines' separation (``paper.baseline_separation_m``) + half the 0.5 m probe spacing
    (the column distance is 1-Lipschitz), wherever that puts it."""
    need = params.safety.d_clear_m + op.clear_margin_m
    n = max(2, int(np.linalg.norm(p1[:2] - p0[:2]) / _PROBE_STEP_M) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    xy = p0[:2] + s * (p1[:2] - p0[:2])
    ceiling = z_top + need + error_bound_m
    kos = keepouts or []
    col_need = baseline_separation_m(params) + _PROBE_STEP_M / 2

    def cols_ok(zz: float) -> bool:
        pts = np.column_stack([xy, np.full(n, zz)])
        return bool(column_distance(pts, kos).min() >= col_need) if kos else True

    while z < ceiling:
        pts = np.column_stack([xy, np.full(n, z)])
        if float(np.min(np.asarray(clearance(pts)))) - error_bound_m >= need and cols_ok(z):
            return z
        z += op.raise_step_m
    z = max(z, ceiling)
    while not cols_ok(z):  # above the mesh: only a column left to clear
        z += op.raise_step_m
    return z


def oblique_survey(scene: Scene, params: PlannerParams, n_uavs: int = 3,
                   launch_enu: FloatArray | None = None, op: ObliqueParams | None = None) -> Plan:
    """The survey (see the module docstring) as a Plan, split into n_uavs pieces."""
    from planner.mission.prep import safe_space
    from planner.scene import launch_points

    op = op or ObliqueParams()
    t0 = time.monotonic()
    launch = launch_points(scene, n_uavs, launch_enu)
    cam = params.camera
    space = safe_space(scene, params)
    eb = float(space.error_bound_m)
    z = survey_altitude_m(scene, params, op)
    h = z - scene.ground_z_m
    b = np.asarray(scene.buildings_mesh.bounds if len(scene.buildings_mesh.faces)
                   else scene.bounds_m)
    th, tv = math.tan(math.radians(cam.hfov_deg) / 2), math.tan(math.radians(cam.vfov_deg) / 2)
    tilt = math.radians(op.tilt_deg)
    interval = params.search.min_capture_interval_s
    legs: list[Leg] = []
    # (heading deg, pitch deg, lines run east-west?); heading = the camera's direction
    for yaw_deg, pitch_deg, ew in ((0, -90, True), (0, -90 + op.tilt_deg, True),
                                   (180, -90 + op.tilt_deg, True), (90, -90 + op.tilt_deg, False),
                                   (270, -90 + op.tilt_deg, False)):
        nadir = pitch_deg == -90
        dist = h if nadir else h / math.cos(tilt)
        along, across = 2 * dist * th, 2 * dist * tv  # image width along the line, height across
        shot_gap, line_gap = (1 - op.front_overlap) * along, (1 - op.side_overlap) * across
        lo, hi = b[0, :2].copy(), b[1, :2].copy()
        a_ax, c_ax = (0, 1) if ew else (1, 0)  # along-line axis, across-line axis
        lo[a_ax] -= along / 2
        hi[a_ax] += along / 2
        if nadir:
            lo[c_ax] -= across / 2
            hi[c_ax] += across / 2
        else:  # widen behind the camera by the look distance
            look = h * math.tan(tilt)
            facing_plus = yaw_deg in (0, 90)  # north (+y) or east (+x)
            if facing_plus:
                lo[c_ax] -= look
            else:
                hi[c_ax] += look
        v_cap = min(params.limits.v_xy_mps, shot_gap / interval)
        for k, c in enumerate(np.arange(lo[c_ax], hi[c_ax] + 1e-6, line_gap)):
            a, e = (lo[a_ax], hi[a_ax]) if k % 2 == 0 else (hi[a_ax], lo[a_ax])
            p0, p1 = np.zeros(3), np.zeros(3)
            p0[a_ax], p1[a_ax], p0[c_ax], p1[c_ax] = a, e, c, c
            p0[2] = p1[2] = clear_line_z(p0, p1, z, space.clearance_m, eb, params,
                                         scene.top_z_m, op)
            n_shot = max(1, int(abs(e - a) // shot_gap))
            legs.append(Leg(np.array([p0, p1]), math.radians(yaw_deg), math.radians(pitch_deg),
                            list(np.linspace(0.0, 1.0, n_shot + 1)), v_cap))
    pieces = split_legs(legs, n_uavs)

    def transit(a: FloatArray, b: FloatArray, yaw: float, kos: list[Keepout]) -> list[Leg]:
        """a to b: climb first (or descend last), the horizontal part at the higher altitude,
        raised where it would not clear the mesh or the other vehicles' launch columns (each
        part rest to rest)."""
        top = clear_line_z(a, b, max(a[2], b[2]), space.clearance_m, eb, params, scene.top_z_m,
                           op, kos)
        pts = [a, np.array([a[0], a[1], top]), np.array([b[0], b[1], top]), b]
        keep = [pts[0]] + [q for p, q in itertools.pairwise(pts) if np.linalg.norm(q - p) > 0.1]
        return [Leg(np.array([p, q]), yaw, 0.0, []) for p, q in itertools.pairwise(keep)]

    def over_columns(lg: Leg, kos: list[Keepout]) -> Leg:
        """A survey line raised (as over an obstacle) where it passes over another vehicle's
        launch column; the same leg when it keeps clear."""
        p0, p1 = lg.pts[0], lg.pts[-1]
        zc = clear_line_z(p0, p1, float(p0[2]), space.clearance_m, eb, params, scene.top_z_m,
                          op, kos)
        if zc <= float(p0[2]):
            return lg
        pts = lg.pts.copy()
        pts[:, 2] = zc
        return Leg(pts, lg.yaw, lg.pitch, lg.at, lg.v_cap_mps)

    def connect(start: FloatArray, piece: list[Leg], kos: list[Keepout]) -> list[Leg]:
        piece = [over_columns(lg, kos) for lg in piece]
        y0 = piece[0].yaw if piece else 0.0
        zs = [lg.pts[0, 2] for lg in piece] or [z]
        up = np.array([start[0], start[1], max(zs)])  # the column above the start
        out = [Leg(np.array([start, up]), y0, 0.0, [])]
        cur = up
        for lg in piece:
            out += transit(cur, lg.pts[0], lg.yaw, kos)
            out.append(lg)
            cur = lg.pts[-1]
        out += transit(cur, up, out[-1].yaw, kos)
        out.append(Leg(np.array([up, start]), out[-1].yaw, 0.0, []))
        return out

    plan = finish_plan(scene, params, launch, pieces, "oblique", t0, connect)
    plan.metrics["survey_altitude_m"] = z
    # the highest line, raised over a launch column included (every line has photos)
    plan.metrics["survey_altitude_max_m"] = max(
        [float(lg.pts[0, 2]) for lg in legs]
        + [float(c.pos_enu[2]) for v in plan.vehicles for c in v.captures])
    plan.metrics["roof_level_m"] = roof_level_m(scene, op)
    return plan


def oblique_plan(scene: Scene, params: PlannerParams, n_uavs: int = 3,
                 launch_enu: FloatArray | None = None) -> Plan:
    """Oblique photography as users fly it, split into n_uavs pieces (the baseline of
    ``reconfleet baseline oblique``; ``planner.baselines.tsp`` holds the TSP one)."""
    return oblique_survey(scene, params, n_uavs, launch_enu)
