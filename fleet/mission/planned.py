"""What a fleet mission measures and plans at this moment, read by the safety watch
(fleet.mission.watch), the report and the daemon's status: the monitor's samples (telemetry in
the plan's ENU frame) and, per vehicle on a planned path, where its setpoints put it now and
how close two such paths come over the prediction horizon.

Each vehicle's path is the one its ``VehicleRun.stream`` says it follows: the plan (mission
clock), the return legs (return clock), the rejoin leg (rejoin clock), its own way home (its
home clock) or a fixed hover point.
"""

from __future__ import annotations

import math
from collections.abc import Mapping

import numpy as np

from fleet.link.protocol import VehicleLink
from fleet.mission.vehicle_run import StreamMode, _VehicleRun
from fleet.safety.monitor import VehicleSample
from fleet.stream.clock import Clock
from fleet.stream.setpoints import Trajectory
from planner.arrays import FloatArray


def _vehicle_samples(vehicles: Mapping[str, VehicleLink],
                    heartbeat_timeout_s: float) -> dict[str, VehicleSample]:
    """The monitor's input: one sample per vehicle with a position (plan ENU); a position
    older than ``heartbeat_timeout_s`` is marked not fresh."""
    out: dict[str, VehicleSample] = {}
    for vid, v in vehicles.items():
        pv = v.pos_vel_enu()
        if pv is None:
            continue
        fresh = v.age_s("position_velocity_ned") < heartbeat_timeout_s
        out[vid] = VehicleSample(vid, pv[0], pv[1], v.link_ok, v.gps_ok,
                                 v.battery_pct if math.isfinite(v.battery_pct) else 100.0,
                                 v.flight_mode, v.in_air, fresh)
    return out


def _planned_positions(runs: Mapping[str, _VehicleRun], clock: Clock, return_clock: Clock | None,
                      rejoin_clock: Clock | None) -> dict[str, FloatArray]:
    """Per streaming vehicle, where its setpoints say it should be now ((3,) plan ENU)."""
    out: dict[str, FloatArray] = {}
    st = clock.state()
    rst = return_clock.state() if return_clock else None
    for vid, r in runs.items():
        if r.stream == StreamMode.PLAN:
            traj = r.gen.trajectory
            out[vid] = traj.position(min(max(st.tau_s, 0.0), traj.duration_s))
        elif r.stream == StreamMode.RETURN and rst is not None and r.return_path is not None:
            out[vid] = r.return_path.position(rst.tau_s)
        elif r.stream == StreamMode.REJOIN and rejoin_clock is not None \
                and r.rejoin_path is not None:
            out[vid] = r.rejoin_path.position(rejoin_clock.state().tau_s)
        elif r.stream == StreamMode.HOVER and r.hover_enu is not None:
            out[vid] = r.hover_enu
        elif r.stream == StreamMode.HOME and r.home_path is not None \
                and r.home_clock is not None:
            out[vid] = r.home_path.position(r.home_clock.state().tau_s)
    return out


def _planned_pair_separation(runs: Mapping[str, _VehicleRun], clock: Clock,
                            return_clock: Clock | None, horizon_s: float,
                            n: int = 9) -> dict[tuple[str, str], float]:
    """Per pair (sorted ids) of vehicles both on a planned path (plan, return legs or their own
    way home), the paths' minimum distance at ``n`` times over the next ``horizon_s`` of path
    time (m)."""
    paths: dict[str, tuple[Trajectory, float]] = {}
    st = clock.state()
    rst = return_clock.state() if return_clock else None
    for vid, r in runs.items():
        if r.stream == StreamMode.PLAN and clock.started:
            paths[vid] = (r.gen.trajectory, st.tau_s)
        elif r.stream == StreamMode.RETURN and rst is not None and r.return_path is not None:
            paths[vid] = (r.return_path, rst.tau_s)
        elif r.stream == StreamMode.HOME and r.home_path is not None \
                and r.home_clock is not None:
            paths[vid] = (r.home_path, r.home_clock.state().tau_s)
    return _pair_min_distance(paths, horizon_s, n)


def _pair_min_distance(paths: Mapping[str, tuple[Trajectory, float]], horizon_s: float,
                       n: int) -> dict[tuple[str, str], float]:
    """Per pair (sorted ids) of ``paths`` (vehicle id -> its path and its path time now, s),
    the two paths' minimum distance (m) at ``n`` times over the next ``horizon_s`` of path time,
    each clamped to its path's [0, duration]: every path evaluated in one call, every pair in
    one array operation. ``_pair_min_distance_reference`` is its loop twin (the tests hold
    them equal)."""
    if len(paths) < 2:
        return {}
    ds = np.linspace(0.0, horizon_s, n)
    ids = sorted(paths)
    pts = np.stack([paths[v][0].positions(np.clip(paths[v][1] + ds, 0.0,
                                                  paths[v][0].duration_s)) for v in ids])
    ia, ib = np.triu_indices(len(ids), k=1)
    d_min = np.min(np.linalg.norm(pts[ia] - pts[ib], axis=2), axis=1)  # (pairs,)
    return {(ids[a], ids[b]): float(d) for a, b, d in zip(ia, ib, d_min, strict=True)}


def _pair_min_distance_reference(paths: Mapping[str, tuple[Trajectory, float]],
                                 horizon_s: float, n: int) -> dict[tuple[str, str], float]:
    """``_pair_min_distance`` one position and one pair at a time (the reference)."""
    if len(paths) < 2:
        return {}
    ds = np.linspace(0.0, horizon_s, n)
    pts: dict[str, FloatArray] = {}
    for vid, (traj, tau) in paths.items():
        ts = np.clip(tau + ds, 0.0, traj.duration_s)
        pts[vid] = np.array([traj.position(float(t)) for t in ts])
    out: dict[tuple[str, str], float] = {}
    ids = sorted(pts)
    for i, a in enumerate(ids):
        for b in ids[i + 1:]:
            out[(a, b)] = float(np.min(np.linalg.norm(pts[a] - pts[b], axis=1)))
    return out
