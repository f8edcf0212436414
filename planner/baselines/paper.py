"""What the comparison plans (the paper's section 4.4; ``reconfleet baseline``) share, in the
plan-file format. The methods themselves are in planner.baselines.oblique and .tsp.

Shared here: ``Leg`` (waypoints flown rest to rest, photos along them), ``_fly`` (the legs one
after another, a hover where the camera is not ready), ``split_legs`` (a list of legs cut into
pieces of about equal length), ``start_points``, ``launch_columns`` and
``baseline_separation_m`` (where the vehicles start and what they keep out of) and
``finish_plan`` (the pieces flown by the vehicles, measured). The methods:

- ``oblique_plan`` (planner.baselines.oblique): oblique photography as users fly it: a double
  grid at the altitude of the target GSD over the roofs, nadir plus a tilted camera in four
  directions, 80/70 % overlap.
- ``tsp_plan`` / ``tsp_plans_at`` (planner.baselines.tsp; its legs: planner.baselines.tsp_route):
  a Smith-style plan (Smith et al. 2018): greedy views on the additive heuristic, a 2-opt tour
  (``tour.open_tour``), flown stopping at each view.

Both are cut into N consecutive pieces of about equal length, one per vehicle, as the paper did
for fairness (oblique: ``split_legs`` at line boundaries; TSP: by tour length between views,
then a view within the separation of another vehicle's launch column is given to that column's
vehicle, ``tsp._to_column_owner``); each vehicle flies from its start point to its piece, flies
it and returns to its start point (oblique: straight up to the survey altitude and down at the
end; TSP: straight or along its roadmap, ``tsp_route.Roadmap.connect``). The pieces are not
planned around each other; what a crew flying them from a shared launch strip would do is done
instead (``finish_plan``):

- every vehicle's legs keep ``baseline_separation_m`` (d_safe + ``separation_margin_m``, where
  the monitor would pause) from the other vehicles' launch columns (``launch_columns``: the
  planner's rule, ``Keepout.launch_column``: from 1 m below the launch point to the start
  point's height, where a vehicle is before it leaves and after it is back); each method's
  ``connect`` routes its legs around them (TSP) or over them (oblique). The one exception: a
  TSP view within that of two columns is flown by the vehicle of the nearer one (a tie: the
  vehicle whose piece it is in; ``tsp._to_column_owner``), so at least half the launch spacing
  from the other (statue, launch points 12 m apart: 6.32 m at 0.975-0.99, 2026-12-25); the
  validity check asks for d_safe there, and the vehicles' separation is kept as everywhere;
- a vehicle whose piece would come closer than that to an earlier vehicle's waits at its start
  point, in ``START_DELAY_STEP_S`` steps, until it does not (at most until every earlier vehicle
  is back: the columns are kept, so from then on it flies alone). Measured on demo (3
  vehicles): the oblique survey's pieces 2 and 3 wait 65 s and 290 s (2026-12-24: they came
  0.66 m and 2.80 m apart; max mission time 1011 -> 1152 s; the same on 2026-12-25 with the
  lines raised over the columns), TSP's piece 2 10 s (2026-12-24: 2.35 m), 15 s since its legs
  keep out of the columns (2026-12-25; max mission time 471 s).

``metrics.valid``/``reasons`` still say whether the result is valid (the validity check of
planner.yardstick.evaluate); ``reconfleet baseline`` writes the plan either way and prints the
verdict (bench/bench_baseline_validity.py checks every baseline plan the benches use).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.frames import wrap_angle_rad
from planner.io.planfile import Capture, Plan, VehiclePlan, plan_params_dict
from planner.params import PlannerParams
from planner.scene.scene import Scene
from planner.search.kernels import Keepout
from planner.traj.trajectory import PiecewiseQuintic, concatenate, hold, min_jerk_through
from planner.yardstick.evaluate import scene_reload_args

log = logging.getLogger(__name__)

# a leg delayed for the camera starts this much after the interval (float round-off)
_INTERVAL_SLACK_S = 1e-4
# a piece that would break the separation waits at its start point in steps of this (s)
START_DELAY_STEP_S = 5.0


@dataclass
class Leg:
    """Waypoints (k >= 2, 3) flown rest to rest; captures at fractions of the leg's arc length
    (``at``, 0..1) with one heading and pitch (``yaw`` is also the heading along the leg)."""

    pts: FloatArray
    yaw: float
    pitch: float
    at: list[float]
    v_cap_mps: float | None = None  # horizontal speed limit of this leg (None: the vehicle's)

    @property
    def length(self) -> float:
        return float(np.linalg.norm(np.diff(self.pts, axis=0), axis=1).sum())


def _fly(legs: list[Leg], limits: Any, interval_s: float = 0.0
         ) -> tuple[PiecewiseQuintic, list[Capture]]:
    """The legs flown one after the other, with their captures. A leg whose first photo would
    come less than the camera's interval_s after the previous photo starts with a hover at its
    start point (every leg starts at rest) until the camera is ready."""
    trajs, caps, t_off = [], [], 0.0
    t_last = -math.inf
    prev = legs[0].yaw if legs else 0.0
    for leg in legs:
        # the heading turns from the previous leg's end to this leg's heading (a line of
        # photos starts with its heading already set: the transit before it turned)
        yaw = np.full(len(leg.pts), math.nan)
        yaw[0] = prev
        yaw[-1] = prev + float(wrap_angle_rad(leg.yaw - prev))
        if len(leg.pts) == 2 and len(leg.at) > 1:
            yaw[0] = yaw[-1]
        lim = limits if leg.v_cap_mps is None else limits.model_copy(
            update={"v_xy_mps": min(limits.v_xy_mps, leg.v_cap_mps)})
        tr = min_jerk_through(leg.pts, None, None, None, (0, 0, 0), (0, 0, 0), lim,
                              yaw_rad=yaw, t_start_s=t_off)
        prev = float(tr.yaw(tr.duration_s))
        times = _capture_times(tr, leg.at)
        wait_s = interval_s + _INTERVAL_SLACK_S - (times[0] - t_last) if times else 0.0
        if wait_s > _INTERVAL_SLACK_S:
            trajs.append(hold(leg.pts[0], float(tr.yaw(t_off)), wait_s, t_off))
            t_off += wait_s
            tr = min_jerk_through(leg.pts, None, None, None, (0, 0, 0), (0, 0, 0), lim,
                                  yaw_rad=yaw, t_start_s=t_off)
            times = _capture_times(tr, leg.at)
        for ts in times:
            caps.append(Capture(ts, tr.position(ts), float(tr.yaw(ts)), leg.pitch))
        t_last = times[-1] if times else t_last
        trajs.append(tr)
        t_off = tr.duration_s
    out = concatenate(trajs)
    return out, caps


def _capture_times(tr: PiecewiseQuintic, at: list[float]) -> list[float]:
    """Times of the captures at fractions ``at`` of the arc length of ``tr``."""
    if not at:
        return []
    t, pos = tr.sample(0.05)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pos, axis=0), axis=1))])
    total = max(s[-1], 1e-9)
    return [float(np.interp(f * total, s, t)) for f in at]


def split_legs(legs: list[Leg], n: int) -> list[list[Leg]]:
    lengths = np.array([lg.length for lg in legs])
    mid = np.cumsum(lengths) - lengths / 2
    total = max(float(lengths.sum()), 1e-9)
    k = np.minimum((mid / total * n).astype(int), n - 1)
    return [[lg for lg, kk in zip(legs, k, strict=True) if kk == i] for i in range(n)]


def start_points(scene: Scene, params: PlannerParams, n: int, launch: FloatArray | None
                 ) -> FloatArray:
    """(n, 3) the vehicles' start points: ``start_alt_m + i launch_stagger_m`` above each
    launch point (the planner's rule, planner.mission.prep.safe_start)."""
    from planner.scene import launch_points

    lp = launch_points(scene, n, launch)
    sf = params.safety
    return np.asarray(lp + np.column_stack([np.zeros((n, 2)), sf.start_alt_m
                                           + np.arange(n) * sf.launch_stagger_m]))


def baseline_separation_m(params: PlannerParams) -> float:
    """What the baselines keep between vehicles and from the other vehicles' launch columns:
    d_safe + the monitor's ``separation_margin_m`` (closer, the monitor would pause a vehicle)."""
    return params.safety.d_safe_m + params.safety.separation_margin_m


def launch_columns(launch: FloatArray, starts: FloatArray) -> list[Keepout]:
    """Every vehicle's launch column (n,) from its launch point (n, 3) to its start (n, 3)."""
    return [Keepout.launch_column(p, s) for p, s in zip(launch, starts, strict=True)]


def finish_plan(scene: Scene, params: PlannerParams, launch: FloatArray, pieces: list[list[Leg]],
                kind: str, t0: float, connect: Any) -> Plan:
    """The pieces flown, one per vehicle, measured: ``connect(start (3,), piece, keepouts)``
    gives a vehicle's legs from its start point and back, out of ``keepouts`` (the other
    vehicles' launch columns); a piece waits at its start for the earlier ones
    (``_wait_for_separation``)."""
    from planner.mission.prep import build_recon, safe_space
    from planner.yardstick.evaluate import plan_metrics

    n = len(pieces)
    starts = start_points(scene, params, n, launch)
    columns = launch_columns(launch, starts)
    sep_m = baseline_separation_m(params)
    vehicles: list[VehiclePlan] = []
    for i, piece in enumerate(pieces):
        legs = connect(starts[i], piece, [c for j, c in enumerate(columns) if j != i])
        tr, caps = _fly(legs, params.limits, params.search.min_capture_interval_s)
        tr, caps = _wait_for_separation(tr, caps, [v.trajectory for v in vehicles], sep_m)
        vehicles.append(VehiclePlan(f"uav{i + 1}", launch[i].copy(), tr, caps))
    plan = Plan(origin=scene.origin, scene_path=scene.source, scene_sha256=scene.sha256,
                params=plan_params_dict(params, n_uavs=n, launch_enu=launch.tolist(),
                                        baseline=kind, **scene_reload_args(scene)),
                vehicles=vehicles, metrics={}, scene_name=scene.name)
    _, _, _, recon = build_recon(scene, params)
    for v in vehicles:
        for c in v.captures:
            recon.commit(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
    space = safe_space(scene, params)
    plan.metrics.update(plan_metrics(plan, params, space.clearance_m, float(space.error_bound_m),
                                     recon=recon))
    plan.metrics["planning_time_s"] = round(time.monotonic() - t0, 3)
    plan.metrics["baseline"] = kind
    return plan


def _wait_for_separation(tr: PiecewiseQuintic, caps: list[Capture],
                         earlier: list[PiecewiseQuintic], sep_m: float
                         ) -> tuple[PiecewiseQuintic, list[Capture]]:
    """``tr`` (and its captures) started after the shortest wait at its start point, a multiple
    of ``START_DELAY_STEP_S``, that keeps ``sep_m`` from every ``earlier`` trajectory (each held
    at its end after it ends); unchanged when none is needed. When no wait up to the earlier
    vehicles' last end time does (a conflict with a vehicle that is back), the plan is left as
    it is, with a warning: its validity check reports the conflict."""
    from planner.mission.separation import min_separation

    def ok(cand: PiecewiseQuintic) -> bool:
        return all(min_separation(cand, o)[0] >= sep_m for o in earlier)

    if not earlier or ok(tr):
        return tr, caps
    last_end = max(o.duration_s for o in earlier)
    p0, yaw0 = tr.position(0.0), float(tr.yaw(0.0))
    k = 1
    while (k - 1) * START_DELAY_STEP_S <= last_end:
        wait_s = k * START_DELAY_STEP_S
        cand = hold(p0, yaw0, wait_s).then(tr)
        if ok(cand):
            log.info("baseline: a piece waits %.0f s at its start point for separation", wait_s)
            return cand, [Capture(c.t_s + wait_s, c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
                          for c in caps]
        k += 1
    log.warning("baseline: no wait at the start point keeps %.1f m from the earlier pieces", sep_m)
    return tr, caps
