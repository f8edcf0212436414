"""A vehicle's own way home while the others fly on (fleet.mission.battery_return): the path
(hover, climb to a transit altitude above everyone, level, descend over its launch point) and
its clearance, in time, from the others' plans, other own returns, vehicles in the air and
keep-out columns. Functions of the mission's state (``m``, a fleet.mission.core.MissionCore).

Arrays: positions (3,) or (k, 3) plan ENU, metres; path times (k,) seconds.
"""

from __future__ import annotations

import logging
import math
from typing import TYPE_CHECKING

import numpy as np

from fleet.mission.phases import _plan_limits
from fleet.mission.vehicle_run import StreamMode
from fleet.stream.setpoints import LegPath, leg_duration_s
from planner.arrays import FloatArray

if TYPE_CHECKING:
    from fleet.mission.core import MissionCore

log = logging.getLogger(__name__)

_HOME_TRIES = 4  # transit altitudes tried, one separation step apart
_CHECK_DT_S = 0.25  # path time between the separation samples


def _others_at(m: MissionCore, vid: str, tau: float, ts: FloatArray, paused: bool
            ) -> list[FloatArray]:
    """Where the other vehicles are planned to be at path times ``ts`` (k,) -> (k, 3) each:
    their plans at ``tau + s`` (held at the stop point when ``paused``), the other own returns
    on their paths, any other vehicle in the air at its measured position."""
    out = []
    for r, run in m.runs.items():
        if r == vid:
            continue
        if run.stream == StreamMode.PLAN and r not in m.dropped:
            traj = run.gen.trajectory
            t = np.full_like(ts, tau) if paused else tau + ts
            t = np.clip(t, 0.0, float(traj.duration_s))
            out.append(np.array([traj.position(float(x)) for x in t]))
        elif run.stream == StreamMode.HOME and run.home_path is not None \
                and run.home_clock is not None:
            s0 = run.home_clock.state().tau_s
            t = np.clip(s0 + (0 * ts if paused else ts), 0.0, run.home_path.duration_s)
            out.append(np.array([run.home_path.position(float(x)) for x in t]))
        else:
            pv = m.vehicles[r].pos_vel_enu()
            if pv is not None and m.vehicles[r].in_air:
                out.append(np.repeat(np.asarray(pv[0])[None, :], len(ts), axis=0))
    return out


def _plan_home_path(m: MissionCore, vid: str, pos: FloatArray, tau: float, lead_s: float,
               paused: bool) -> tuple[LegPath, float, bool]:
    """The return path from ``pos`` (3,) plan ENU (a hover there for ``lead_s`` first: the
    offboard entry), its transit altitude and whether it keeps the planned separation from the
    others (``others_at``) and the keep-outs."""
    lim = _plan_limits(m)
    step = m.safety.d_safe_m + m.safety.separation_margin_m
    sep = m.safety.planned_separation_m
    tops = [float(pos[2])] + [k.z_high_m for k in m.keepouts]
    for r, run in m.runs.items():
        if r != vid and run.stream == StreamMode.PLAN and r not in m.dropped:
            traj = run.gen.trajectory
            ts = np.linspace(min(tau, traj.duration_s), traj.duration_s, 200)
            tops.append(float(max(traj.position(float(t))[2] for t in ts)))
    home = m.launch_enu[vid]
    start_z = float(m.vplans[vid].trajectory.position(0.0)[2])
    yaw = m.vehicles[vid].yaw_rad
    path: LegPath | None = None
    z_t = max(tops) + step
    for k in range(_HOME_TRIES):
        z_t = max(tops) + step * (k + 1)
        wps = np.array([pos, pos, [pos[0], pos[1], z_t], [home[0], home[1], z_t],
                        [home[0], home[1], start_z]], dtype=np.float64)
        durs = [lead_s]
        for leg in range(1, 4):
            a, b = wps[leg], wps[leg + 1]
            v_max = lim.v_xy_mps if leg == 2 else (lim.v_up_mps if b[2] > a[2]
                                                   else lim.v_down_mps)
            durs.append(leg_duration_s(float(np.linalg.norm(b - a)),
                                       min(v_max, m.tol.return_speed_mps), lim.a_max_mps2))
        path = LegPath(wps, durs, yaw if math.isfinite(yaw) else 0.0)
        d_min = _clearance_m(m, vid, path, 0.0, tau, paused)
        if d_min >= sep:
            return path, z_t, True
        log.debug("%s: return via %.1f m comes %.1f m near the others", vid, z_t, d_min)
    assert path is not None
    return path, z_t, False


def _clearance_m(m: MissionCore, vid: str, path: LegPath, s0: float, tau: float,
                 paused: bool) -> float:
    """The smallest distance (m) from ``path`` after its time ``s0`` to the others
    (``others_at`` from mission time ``tau``) and to the keep-out columns (``MissionCore.keepouts``;
    this vehicle's own excluded)."""
    ts = np.arange(0.0, max(path.duration_s - s0, 0.0) + _CHECK_DT_S, _CHECK_DT_S)
    pts = np.array([path.position(float(s0 + t)) for t in ts])
    d = [np.linalg.norm(pts - q, axis=1) for q in _others_at(m, vid, tau, ts, paused)]
    own = m.runs[vid].home_keepouts
    d += [ko.distance(pts) for ko in m.keepouts if not any(ko is k for k in own)]
    return float(min((float(np.min(x)) for x in d), default=math.inf))


