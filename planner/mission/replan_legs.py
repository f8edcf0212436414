"""The pieces a re-plan (planner.mission.replan) builds a remaining vehicle's new trajectory from:
the dropped vehicle's keep-out column, the vehicle's own path kept up to a keep-out conflict, the
C2 bridge off it, the last-resort brake, and the splice of the new trajectory onto the old one.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.mission.track import Track
from planner.params import ReplanParams
from planner.search.kernels import Keepout, column_distance, quintic_coeffs
from planner.traj.polynomials import shift_coeffs
from planner.traj.trajectory import PiecewiseQuintic


def drop_keepout(last_pos_enu: FloatArray, ground_z_m: float, rp: ReplanParams) -> Keepout:
    """The column a dropped vehicle may be anywhere in from now on (Hold at its last position,
    or Land below it): from below the ground to ``keepout_top_margin_m`` above it."""
    p = np.asarray(last_pos_enu, dtype=np.float64)
    return Keepout(p[:2].copy(), float(ground_z_m) - 1.0, float(p[2]) + rp.keepout_top_margin_m)


def splice(old: PiecewiseQuintic, new: PiecewiseQuintic, t_s: float) -> PiecewiseQuintic:
    """``old`` before ``t_s``, ``new`` from ``t_s`` (``new`` starts at ``t_s``). The segment of
    ``old`` holding ``t_s`` is cut there (the same polynomial, shorter); after ``old``'s end the
    gap is its end point held at rest."""
    if abs(new.start_s - t_s) > 1e-9:
        raise ValueError(f"the new trajectory starts at {new.start_s:g} s, not {t_s:g} s")
    if t_s <= old.start_s + 1e-9:
        return new
    t0, T, C = list(old.t0_s), list(old.T_s), list(old.coeffs)
    if t_s < old.duration_s - 1e-9:
        k = int(np.searchsorted(old.t0_s, t_s, side="right")) - 1
        cut = t_s - float(old.t0_s[k])
        n = k + 1 if cut > 1e-9 else k
        t0, T, C = t0[:n], T[:n], C[:n]
        if cut > 1e-9:
            T[k] = cut
    elif t_s > old.duration_s + 1e-9:
        end = old.end_state()
        c = np.zeros((4, 6))
        c[:3, 0] = end.pos_enu
        c[3, 0] = end.yaw_rad
        t0.append(old.duration_s)
        T.append(t_s - old.duration_s)
        C.append(c)
    return PiecewiseQuintic(np.concatenate([t0, new.t0_s]), np.concatenate([T, new.T_s]),
                            np.concatenate([np.asarray(C).reshape(-1, 4, 6), new.coeffs]))


def _own_end_s(vp: Any) -> float:
    """Where a vehicle's own work ends: its last capture (its return legs follow)."""
    return max((float(c.t_s) for c in vp.captures), default=float(vp.trajectory.start_s))


def _conflict_s(traj: PiecewiseQuintic, t_from: float, t_to: float, kos: Sequence[Keepout],
                sep_m: float) -> float:
    """First time in [t_from, t_to] at which traj is closer than sep_m to a keep-out (inf)."""
    if t_to <= t_from or not kos:
        return math.inf
    vmax = max(traj.max_speed_mps(), 1e-3)
    n = max(2, math.ceil(vmax * (t_to - t_from) / 0.2) + 1)
    t = np.linspace(t_from, t_to, n)
    pts = traj.position(t)
    d = column_distance(pts, kos)
    bad = np.nonzero(d < sep_m + 0.2)[0]
    return float(t[bad[0]]) if len(bad) else math.inf


def _keep_until(traj: PiecewiseQuintic, t_s: float, limit_s: float) -> float:
    """The last knot of traj in [t_s, limit_s] (t_s when there is none)."""
    kn = traj.knot_times_s()
    ok = kn[(kn >= t_s) & (kn <= limit_s)]
    return float(ok[-1]) if len(ok) else t_s


def last_photo_before_s(vp: Any, done: Sequence[Any], t_s: float) -> float | None:
    """The time of the vehicle's last photo at or before the cut ``t_s``: of its plan's
    captures (those a spliced plan keeps) and of ``done`` (taken or due before the splice;
    objects with t_s); None when there is none. The re-plan's new photos are spaced from it."""
    times = [float(c.t_s) for c in [*vp.captures, *done]
             if getattr(c, "t_s", None) is not None and float(c.t_s) <= t_s]
    return max(times, default=None)


def _kept_track(vp: Any, state: tuple[FloatArray, FloatArray, FloatArray], t_s: float,
                t_keep: float, t_prior_capture_s: float | None = None) -> Track:
    """A Track starting at t_s holding the old trajectory's segments on [t_s, t_keep];
    ``t_prior_capture_s``: the last photo before t_s (``last_photo_before_s``), which the
    camera's interval counts from."""
    traj: PiecewiseQuintic = vp.trajectory
    start = np.asarray(traj.position(0.0), dtype=np.float64)
    tr = Track(vid=str(vp.id), launch=np.asarray(vp.launch_enu, dtype=np.float64).copy(),
               start=start, pos=np.asarray(state[0], dtype=np.float64).copy(),
               vel=np.asarray(state[1], dtype=np.float64).copy(), t_end=t_s)
    tr.yaw_cont = float(traj.yaw(t_s))
    tr.t_prior_capture_s = t_prior_capture_s
    if t_keep > t_s:
        k0 = min(int(np.searchsorted(traj.t0_s, t_s, side="right")) - 1, traj.n_segments - 1)
        k = k0
        while k < traj.n_segments and float(traj.t0_s[k]) < t_keep - 1e-9:
            a = max(t_s, float(traj.t0_s[k]))
            b = min(t_keep, float(traj.t0_s[k] + traj.T_s[k]))
            c = shift_coeffs(np.asarray(traj.coeffs[k])[None], np.array([a - traj.t0_s[k]]))[0]
            tr.add(c[:3], b - a, traj.position(b), traj.derivative(b, 1), yaw_row=c[3])
            k += 1
        for cap in vp.captures:
            if t_s < float(cap.t_s) <= t_keep:
                tr.insert_capture(float(cap.t_s), np.asarray(cap.pos_enu), float(cap.yaw_rad),
                                  float(cap.gimbal_pitch_rad))
        caps = [c for c in vp.captures if float(c.t_s) <= t_keep]
        if caps:
            tr.yaw = float(caps[-1].yaw_rad)
    return tr


def _bridge(tr: Track, acc: FloatArray, prep: Any, others: list[Any], kos: list[Keepout],
            rp: ReplanParams) -> bool:
    """Append one quintic from the track's end (pos, vel, acc) to the same velocity at zero
    acceleration, if safe and within the limits (the searches start at zero acceleration)."""
    if float(np.linalg.norm(acc)) < 1e-9:
        return True
    lim = prep.params.limits
    p0, v0, a0 = tr.pos[None, :], tr.vel[None, :], np.asarray(acc, float)[None, :]
    y0 = float(tr.yaw_cont if tr.yaw_cont is not None else 0.0)
    for T in rp.bridge_times_s:
        Ta = np.array([float(T)])
        p1 = p0 + v0 * T + a0 * T * T / 6.0
        co = quintic_coeffs(p0, v0, a0, p1, v0, np.zeros((1, 3)), Ta)
        c4 = np.zeros((1, 4, 6))
        c4[0, :3] = co[0]
        c4[0, 3, 0] = y0
        seg = PiecewiseQuintic([tr.t_end], Ta, c4)
        if seg.check_limits(lim):
            continue
        ok, _, _ = prep.search.safety.check(co, Ta, tr.t_end, others, kos)
        if ok[0]:
            tr.add(co[0], float(T), p1[0], v0[0], yaw_row=c4[0, 3])
            return True
    return False


def _brake_from(tr: Track, acc: FloatArray, prep: Any, others: list[Any], kos: list[Keepout],
                rp: ReplanParams) -> bool:
    """From (pos, vel, acc) to rest straight ahead, gentlest safe one (the last resort)."""
    lim = prep.params.limits
    speed = float(np.linalg.norm(tr.vel))
    for f in (1.0, 1.6, 2.5):
        T = max(2.5 * speed / lim.a_max_mps2, 1.0) * f
        Ta = np.array([T])
        end = tr.pos + tr.vel * T / 2
        z = np.zeros((1, 3))
        co = quintic_coeffs(tr.pos[None, :], tr.vel[None, :], np.asarray(acc, float)[None, :],
                            end[None, :], z, z, Ta)
        ok, _, _ = prep.search.safety.check(co, Ta, tr.t_end, others, kos)
        if ok[0]:
            yaw = np.zeros(6)
            yaw[0] = float(tr.yaw_cont if tr.yaw_cont is not None else 0.0)
            tr.add(co[0], T, end, np.zeros(3), yaw_row=yaw)
            return True
    return False


__all__ = ["drop_keepout", "last_photo_before_s", "splice"]
