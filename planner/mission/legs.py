"""How a vehicle's track grows inside planner.mission.outer_loop: a search's path appended (refit,
captures,
commits), braking, hovering, and the return legs home. A viewpoint less than the camera's
``min_capture_interval_s`` after the track's last photo (where the refit could not space it,
planner.traj.capture_spacing) is flown through without a photo and its coverage not counted.

``apply_search`` appends the longest prefix of a search's steps whose end the vehicle can brake
from and then hover at while the others fly what they have planned (the search itself only
checks braking; ``search_support.hover_safe``), as its refit (planner.traj.refit) when that is safe
and otherwise as the search's own segments, then the mid-segment captures, and commits every
capture to the ReconState at its actual position; a viewpoint whose photo would add too little
(planner.recon.capture_gain) is flown through without a photo. ``return_home`` plans the return to
rest at
the start point: a search towards it (d_end = 1.5 d_ext; it may capture on the way), then
braking and straight rest-to-rest legs (direct; else over the start point, then down; else up
above the scene, across, down; else up above everything the others fly), each checked; if
another vehicle is in the way, the vehicle hovers in checked 5 s steps (until a minute after
the others' plans end) and retries; PlanningError when nothing works.
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.errors import PlanningError
from planner.mission.track import Track
from planner.recon.capture_gain import capture_gain, gain_rule_on
from planner.search.kernels import Keepout, Timeline, hover_safe, quintic_coeffs, stop_segments
from planner.search.search_types import SearchResult, Step
from planner.traj.capture_spacing import interval_clear
from planner.traj.refit import mid_captures, prefix_lengths, refit

log = logging.getLogger(__name__)


def _hover_safe_prefix(tr: Track, steps: list[Step], prep: Any, others: list[Timeline] | None,
                       kos: list[Keepout] | None) -> tuple[list[Step], Any]:
    """The search's steps (all, else the longest of 3/4, 1/2, 1/4 of them) whose end the vehicle
    can brake from and hover at while the others fly what they have planned
    (search_support.hover_safe: the search only checks the braking itself), with their refit
    (or None). ([], None) when no prefix qualifies: the vehicle stays at its current end."""
    if not steps:
        return [], None
    sep = prep.params.safety.planned_separation_m
    for n in prefix_lengths(len(steps), 1):
        sub = steps[:n]
        fit = None
        if prep.params.search.refit and others is not None and kos is not None:
            fit = refit(tr, sub, prep, others, kos)
        t_end = tr.t_end + sum(float(f[1]) for f in fit or []) + sum(
            st.T_s for st in sub[len(fit or []):])
        pos, vel = (fit[-1][2], fit[-1][3]) if fit and len(fit) == n else (sub[-1].end_pos,
                                                                            sub[-1].end_vel)
        if others is None or hover_safe(pos, vel, t_end, others, prep.params.limits, sep):
            return sub, fit
        log.debug("path of %d steps ends where the vehicle cannot hover safely", n)
    return [], None


def apply_search(tr: Track, res: SearchResult, prep: Any, others: list[Timeline] | None = None,
                 kos: list[Keepout] | None = None) -> int:
    """Append a search's path to the track (its minimum-jerk refit when that is safe, else the
    search's own segments) and commit its viewpoints to the ReconState. Returns the number of
    the search's steps appended: 0 when it found none, or when no prefix of its path ends where
    the vehicle can hover safely (the track is then unchanged; planner.mission.outer_loop
    offers the task to another vehicle, planner.mission.balance.hand_over)."""
    steps, fit = _hover_safe_prefix(tr, res.steps, prep, others, kos)
    if not steps:
        return 0
    committed = False
    first = tr.n_segments()
    skipped: list[tuple[float, float, FloatArray, float, float]] = []  # gain, t, pos, yaw, pitch
    for k, st in enumerate(steps):
        cap = None
        if st.cand >= 0 and st.yaw_rad is not None and st.pitch_rad is not None:
            cap = (float(st.yaw_rad), float(st.pitch_rad))
        seg = None if fit is None or k >= len(fit) else fit[k]  # None: the search's own
        # a viewpoint whose photo adds too little (planner.recon.capture_gain) is flown through, its
        # heading kept (so the next viewpoint's turn stays within the yaw-rate limit), no photo
        view = cap is not None
        t_cap = tr.t_end + (st.T_s if seg is None else float(seg[1]))
        if view and not _interval_free(tr, t_cap, prep):
            # the camera cannot take it yet (planner.traj.capture_spacing): flown through
            log.debug("%s: viewpoint at t %.2f s within the capture interval, no photo", tr.vid,
                      t_cap)
            view = False
        if view and cap is not None and gain_rule_on(prep):
            end = st.end_pos if seg is None else seg[2]
            g = capture_gain(prep, end, cap[0], cap[1])
            view = g >= prep.params.search.capture_min_gain
            if not view:
                skipped.append((g, t_cap, np.asarray(end, dtype=np.float64), cap[0], cap[1]))
        if seg is None:
            tr.add(st.coeffs, st.T_s, st.end_pos, st.end_vel, cap, turn=True, photo=view)
        else:
            co, T, pe, ve, yrow = seg
            tr.add(co, T, pe, ve, cap, yaw_row=yrow, photo=view)
        if view:
            assert st.yaw_rad is not None and st.pitch_rad is not None
            # the capture's actual position (a smoothed refit moves it off the lattice point)
            prep.recon.commit(tr.pos.copy(), st.yaw_rad, st.pitch_rad)
            committed = True
    if not committed and skipped:
        # every viewpoint was below the rule: the best of them is still taken when it gains
        # anything, so a search towards a hard spot always makes progress
        g, t, pos, yaw, pitch = max(skipped, key=lambda x: x[0])
        if g > 0 and _interval_free(tr, t, prep):
            tr.insert_capture(t, pos, yaw, pitch)
            prep.recon.commit(pos, yaw, pitch)
            committed = True
    if fit is not None:
        committed = mid_captures(tr, first, prep) > 0 or committed
    if committed:
        prep.search.invalidate()
    return len(steps)


def _interval_free(tr: Track, t_s: float, prep: Any) -> bool:
    """A photo at t_s is at least the camera's ``min_capture_interval_s`` from every capture
    the track has, and from the photo before it (``Track.t_prior_capture_s``: a re-plan's kept
    part), so the camera could take it (planner.traj.capture_spacing.interval_clear)."""
    return interval_clear(tr.photo_times_s(), t_s, prep.params.search.min_capture_interval_s)


def _leg(tr: Track, target: FloatArray, prep: Any, others: list[Timeline],
         kos: list[Keepout]) -> list[tuple[FloatArray, float, FloatArray, FloatArray]] | None:
    """A leg from the track's end state to rest at target (minimum jerk through points every
    <= 8 m of the straight line, planner.traj.trajectory's time allocation), if safe: its segments
    as (coeffs (3, 6), T, end_pos, end_vel); None when unsafe or infeasible."""
    from planner.traj.trajectory import TrajectoryLimitError, min_jerk_through

    dist = float(np.linalg.norm(target - tr.pos))
    if dist < 1e-3 and float(np.linalg.norm(tr.vel)) < 1e-6:
        return []
    n = max(1, math.ceil(dist / 8.0))
    pts = tr.pos + np.linspace(0.0, 1.0, n + 1)[:, None] * (target - tr.pos)
    try:
        leg = min_jerk_through(pts, None, tr.vel, np.zeros(3), (0, 0, 0), (0, 0, 0),
                               prep.params.limits, t_start_s=tr.t_end)
    except (TrajectoryLimitError, ValueError):
        return None
    co = np.asarray(leg.coeffs)[:, :3, :]
    T = np.asarray(leg.T_s)
    safe, clr, sep = prep.search.safety.check(co, T, np.asarray(leg.t0_s), others, kos)
    if not safe.all():
        log.debug("%s: leg to %s unsafe (clearance %.1f m, separation %.1f m)", tr.vid,
                  np.round(target, 1), clr.min(), sep.min())
        return None
    ends = leg.t0_s + leg.T_s
    return [(co[k], float(T[k]), leg.position(ends[k]), leg.derivative(ends[k], 1))
            for k in range(len(T))]


def brake(tr: Track, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    """Brake to rest straight ahead (the search keeps this possible from every node when it is
    planned; a vehicle planned later may since have taken that space, so gentler, longer
    braking legs are tried too)."""
    if float(np.linalg.norm(tr.vel)) < 1e-6:
        return True
    _, T = stop_segments(tr.pos[None, :], tr.vel[None, :], prep.params.limits)
    for f in (1.0, 1.6, 2.5):
        Tf = T * f
        end = tr.pos + tr.vel * Tf[0] / 2
        cf = quintic_coeffs(tr.pos[None, :], tr.vel[None, :], np.zeros((1, 3)), end[None, :],
                            np.zeros((1, 3)), np.zeros((1, 3)), Tf)
        ok, clr, sep = prep.search.safety.check(cf, Tf, tr.t_end, others, kos)
        if ok[0]:
            tr.add(cf[0], float(Tf[0]), end, np.zeros(3))
            return True
        log.debug("%s: braking x%.1f unsafe at t %.0f (clearance %.1f m, separation %.1f m)",
                  tr.vid, f, tr.t_end, clr[0], sep[0])
    return False


def hold(tr: Track, T_s: float, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    """Hover at rest for T_s if that is safe from the other vehicles."""
    co = np.zeros((1, 3, 6))
    co[0, :, 0] = tr.pos
    ok, _, _ = prep.search.safety.check(co, np.array([T_s]), tr.t_end, others, kos)
    if ok[0]:
        tr.add(co[0], T_s, tr.pos.copy(), np.zeros(3))
    return bool(ok[0])


def _routes(tr: Track, prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    home = tr.start
    sf = prep.params.safety
    z_safe = prep.scene.top_z_m + sf.d_clear_m + sf.return_over_top_m
    # last resort: above every point the others fly or hover at from now on (their guaranteed
    # boxes: a segment can peak between its knots) and every keep-out column's top (a dropped
    # vehicle's column in a re-plan can stand higher than z_safe); + the planned separation and
    # the safety test's slack (its sampled bound sits below the true distance)
    boxes = [o.box_between(tr.t_end, math.inf) for o in others]
    z_top = max([z_safe, *[float(b[1][2]) for b in boxes if b is not None],
                 *[float(k.z_high_m) for k in kos]])
    z_top += sf.planned_separation_m + sf.return_top_slack_m
    routes = [
        [home],
        [np.array([home[0], home[1], max(tr.pos[2], home[2])]), home],
        [np.array([tr.pos[0], tr.pos[1], max(z_safe, tr.pos[2])]),
         np.array([home[0], home[1], max(z_safe, tr.pos[2])]), home],
        [np.array([tr.pos[0], tr.pos[1], max(z_top, tr.pos[2])]),
         np.array([home[0], home[1], max(z_top, tr.pos[2])]), home],
    ]
    for route in routes:
        n0 = tr.n_segments()
        saved = (tr.pos, tr.vel, tr.t_end)
        for target in route:
            leg = _leg(tr, target, prep, others, kos)
            if leg is None:
                break
            for co, T, pe, ve in leg:
                tr.add(co, T, pe, ve)
            tr.pos, tr.vel = target.copy(), np.zeros(3)
        else:
            return True
        tr.truncate(n0, *saved)
    return False


def return_home(tr: Track, others: list[Timeline], kos: list[Keepout], prep: Any) -> None:
    """Plan the return to rest at the start point (see the module docstring)."""
    d_ext = prep.search.d_ext
    home = tr.start
    if np.linalg.norm(tr.pos[:2] - home[:2]) > 2 * d_ext:
        res = prep.search.search(tr.state(), home[:2], others, kos, d_end_m=1.5 * d_ext)
        apply_search(tr, res, prep, others, kos)
    n0, saved = tr.n_segments(), (tr.pos, tr.vel, tr.t_end)
    if brake(tr, prep, others, kos) and _routes(tr, prep, others, kos):
        return
    tr.truncate(n0, *saved)
    if _routes(tr, prep, others, kos):  # straight from the moving state
        return
    # another vehicle is in the way: brake, then hover in 5 s steps (each checked) and retry,
    # until a minute after the last other vehicle's planned end (at least 3 minutes)
    if brake(tr, prep, others, kos):
        last = max([tr.t_end, *[o.end_s for o in others]])
        for _ in range(max(36, math.ceil((last + 60.0 - tr.t_end) / 5.0))):
            if not hold(tr, 5.0, prep, others, kos):
                break
            if _routes(tr, prep, others, kos):
                return
    tr.truncate(n0, *saved)  # no hover left behind: a caller may retry from here
    raise PlanningError("no safe return leg to the start point from "
                        f"({tr.pos[0]:.0f}, {tr.pos[1]:.0f}, {tr.pos[2]:.0f})", vehicle_id=tr.vid)


__all__ = ["apply_search", "brake", "hold", "return_home"]
