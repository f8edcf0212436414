"""One timing rule for every method (issue 13): re-time a plan's geometric path before J is
compared.

Jerk energy J falls as T^-5, so J compares time allocation rules as much as paths: one 10 m
rest-to-rest leg costs 0.86 J_ref flown at the limits and 0.04 J_ref re-timed. ``retime_plan``
therefore keeps each vehicle's *geometric path* and replaces its timing by one rule:

- **the path**: the positions at the trajectory's segment junctions (knots), consecutive knots
  closer than ``merge_m`` merged (hovers), with the heading at each knot; a knot where the
  original flight is at rest (speed < ``stop_speed_mps``) stays a stop (a stop-and-shoot method
  keeps its stops: they are how it takes its photos);
- **the rule** (``RetimeParams``, the same for every method, independent of the plan's own
  search parameters): between stops, a minimum-jerk spline through the knots
  (planner.traj.trajectory.min_jerk_through) with the time allocation at ``speed_fraction`` of the
  vehicle's speed limits, re-timed for J + rho T with rho = ``time_price_jref_per_s`` J_ref
  (planner.traj.refit.price_time, at most ``max_stretch`` x the allocation), in chunks of at most
  ``chunk_knots`` knots (each chunk starts in the previous chunk's end state with a free end
  velocity, as the planner's refits do; the last ends at rest; a chunk whose allocation fails
  is fitted at the full limits, then ending at rest, and if it still fails the chunk before it
  ends at rest: rare, logged at debug level);
- **equal time**: ``energy_at_time(J, T, T_common)`` = J (T / T_common)^5, exact for a uniform
  time scaling (which stays within the limits when T_common >= T).

The re-timed trajectories measure J only: the validity check (planner.yardstick.evaluate) is
applied to
the plan as written, and the spline between knots may differ from the plan's by a little.
"""

from __future__ import annotations

import itertools
import logging
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from planner.arrays import BoolArray, FloatArray
from planner.params import VehicleLimits
from planner.traj.trajectory import PiecewiseQuintic, concatenate, reference_jerk_energy

log = logging.getLogger(__name__)


class RetimeParams(BaseModel):
    """The common timing rule (see the module docstring)."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    speed_fraction: float = Field(0.8, gt=0.1, le=1.0, description="of the speed limits")
    time_price_jref_per_s: float = Field(0.02, ge=0, description="rho / J_ref")
    max_stretch: float = Field(3.0, ge=1.0)
    stop_speed_mps: float = Field(0.05, gt=0, description="a knot slower than this is a stop")
    merge_m: float = Field(0.01, gt=0, description="knots closer than this are one")
    chunk_knots: int = Field(80, ge=3, le=2000)


def geometric_path(traj: PiecewiseQuintic, rp: RetimeParams) -> tuple[FloatArray, FloatArray,
                                                                      BoolArray]:
    """Knots (k, 3) ENU m, headings (k,) rad and stop flags (k,) of a trajectory."""
    tk = np.concatenate([np.asarray(traj.t0_s), [traj.duration_s]])
    pos = np.asarray(traj.position(tk))
    yaw = np.asarray(traj.yaw(tk))
    speed = np.linalg.norm(np.asarray(traj.derivative(tk, 1)), axis=1)
    keep = [0]
    stop = [True]
    for i in range(1, len(tk)):
        if np.linalg.norm(pos[i] - pos[keep[-1]]) < rp.merge_m:
            stop[-1] = stop[-1] or bool(speed[i] < rp.stop_speed_mps)
            continue
        keep.append(i)
        stop.append(bool(speed[i] < rp.stop_speed_mps))
    stop[-1] = True
    return pos[keep], yaw[keep], np.array(stop)


def _fit_chunk(pts: FloatArray, yaws: FloatArray, v0: FloatArray, rest_end: bool, t0: float,
               limits: VehicleLimits, rp: RetimeParams) -> PiecewiseQuintic:
    """The rule on one chunk; when its time allocation fails (rare: a start state the rule's
    speed fraction cannot absorb), the same at the full limits, then ending at rest."""
    from planner.traj.trajectory import TrajectoryLimitError

    tries = ((rp.speed_fraction, rest_end), (1.0, rest_end), (1.0, True))
    for k, (frac, rest) in enumerate(tries):
        try:
            return _fit_once(pts, yaws, v0, rest, t0, limits, rp, frac)
        except (TrajectoryLimitError, ValueError):
            if k == len(tries) - 1:
                raise
            log.debug("retime: chunk of %d knots failed at fraction %.2f", len(pts), frac)
    raise AssertionError("unreachable")


def _fit_once(pts: FloatArray, yaws: FloatArray, v0: FloatArray, rest_end: bool, t0: float,
              limits: VehicleLimits, rp: RetimeParams, frac: float) -> PiecewiseQuintic:
    from planner.traj.refit import price_time
    from planner.traj.trajectory import min_jerk_through

    f = frac
    need = max(float(np.hypot(v0[0], v0[1])) / limits.v_xy_mps,
               max(float(v0[2]), 0.0) / limits.v_up_mps, max(-float(v0[2]), 0.0)
               / limits.v_down_mps)
    f = min(1.0, max(f, 1.02 * need))
    lim = limits.model_copy(update={"v_xy_mps": limits.v_xy_mps * f,
                                    "v_up_mps": limits.v_up_mps * f,
                                    "v_down_mps": limits.v_down_mps * f})
    v_end = np.zeros(3) if rest_end else None
    fit = min_jerk_through(pts, None, v0, np.zeros(3), v_end, (0, 0, 0), lim, yaw_rad=yaws,
                           t_start_s=t0)
    rho = rp.time_price_jref_per_s * reference_jerk_energy(limits)
    return price_time(fit, pts, yaws, v0, rho, rp.max_stretch, lim, v_end)


def retime_trajectory(traj: PiecewiseQuintic, limits: VehicleLimits,
                      rp: RetimeParams | None = None) -> PiecewiseQuintic:
    """The trajectory's geometric path flown by the common rule (see the module docstring)."""
    rp = rp or RetimeParams()
    pts, yaws, stop = geometric_path(traj, rp)
    if len(pts) < 2:
        return traj
    yaws = np.unwrap(yaws)
    parts: list[PiecewiseQuintic] = []
    t = float(traj.start_s)
    stops = np.flatnonzero(stop)
    from planner.traj.trajectory import TrajectoryLimitError

    for a, b in itertools.pairwise(stops):
        v0 = np.zeros(3)
        i = int(a)
        starts: list[tuple[int, FloatArray, float]] = []  # (first knot, v0, t0) of each part
        while i < b:
            j = min(int(b), i + rp.chunk_knots - 1)
            try:
                piece = _fit_chunk(pts[i:j + 1], yaws[i:j + 1], v0, j == b, t, limits, rp)
            except TrajectoryLimitError:
                if not starts or not np.any(v0):
                    raise
                # the previous chunk left a state this one cannot absorb: end it at rest
                pi, pv0, pt0 = starts[-1]
                parts[-1] = _fit_chunk(pts[pi:i + 1], yaws[pi:i + 1], pv0, True, pt0, limits, rp)
                v0, t = np.zeros(3), float(parts[-1].duration_s)
                continue
            starts.append((i, v0, t))
            parts.append(piece)
            end = piece.end_state()
            v0, t, i = np.asarray(end.vel_enu), float(piece.duration_s), j
    return concatenate(parts)


def retime_plan(plan: Any, limits: VehicleLimits | None = None,
                rp: RetimeParams | None = None) -> list[PiecewiseQuintic]:
    """Every vehicle's trajectory re-timed by the common rule (same order as plan.vehicles)."""
    lim = limits or plan.planner_params().limits
    return [retime_trajectory(v.trajectory, lim, rp) for v in plan.vehicles]


def energy_at_time(j: float, t_s: float, t_common_s: float) -> float:
    """J of a trajectory of duration t_s uniformly re-scaled to t_common_s: J (t / t_common)^5."""
    return float(j * (t_s / t_common_s) ** 5)


def retimed_figures(plan: Any, limits: VehicleLimits | None = None,
                    rp: RetimeParams | None = None) -> dict[str, Any]:
    """J / J_ref and times of the re-timed plan: ``energy_retimed`` (sum over vehicles),
    ``max_time_retimed_s``, ``mean_time_retimed_s`` and, per vehicle, J and duration (for
    ``energy_at_time``)."""
    lim = limits or plan.planner_params().limits
    trs = retime_plan(plan, lim, rp)
    jref = reference_jerk_energy(lim)
    j = [t.jerk_energy() / jref for t in trs]
    d = [float(t.duration_s - t.start_s) for t in trs]
    return {"energy_retimed": float(sum(j)), "energy_retimed_per_vehicle": j,
            "time_retimed_per_vehicle_s": d, "max_time_retimed_s": max(d),
            "mean_time_retimed_s": float(np.mean(d)), "trajectories": trs}
