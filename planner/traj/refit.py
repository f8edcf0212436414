"""The refit of a search's path (planner.mission.legs): a re-timed minimum-jerk spline through its
nodes, and the captures along it.

The path search (planner.search.hybrid_astar) returns a chain of quintic segments through lattice
candidates,
each a hop of d_ext +- r_neib ending at cruise speed (or slower, planner.search.hops) with a = 0,
with a turn at every node.
``refit`` replaces it by one minimum-jerk spline (planner.traj.trajectory.min_jerk_through, its own
time allocation within ``refit_limits``, yaw knots = the captures' headings) from the track's end
state with a free end velocity, when that is as safe as the search's segments were (clearance,
separation, keep-outs, a safe stop at its end). Tried in order: the refit's speed fraction, then
the full limits (another timing may pass the other vehicles); the whole path, then its first
3/4, 1/2, 1/4 (the prefix then ends in the search's own state at its last node, where the
search's remaining segments, shifted in time and re-checked, carry on). A path whose refit
fails entirely keeps the search's segments (their fixed node velocities make them 10-50 times
costlier in jerk).

Re-timing (``price_time``; our choice, the paper has no time allocation rule). The allocation
makes every segment as fast as the limits allow, so turns are flown at the acceleration limit,
where jerk is highest; jerk energy of a segment falls as T^-5 when it is flown slower. So the
spline's times are then re-chosen to lower J + rho * (duration), rho =
``time_price_jref_per_s`` * J_ref: the classic energy-time trade-off of minimum-snap/jerk
planning. An isolated segment's optimum is T = (5 J T^5 / rho)^(1/6), so each pass stretches
every segment by ``(5 J_k / (rho T_k))^(1/6)`` (clipped to [1, 1.6], at most
``time_price_max_stretch`` times its allocated time; never shortened, so the limits still hold,
checked exactly) while the total cost falls. Straight segments are left at the speed limit;
sharp turns are flown slower (effect: the ablations in docs/benchmarks.md).

Capture interval (planner.traj.capture_spacing; our choice). After the re-timing, the time
between two photographed knots (and from the track's last photo to the first) is stretched to
at least ``min_capture_interval_s``, the camera's shortest interval, so every viewpoint photo is
one the camera can take (this keeps the photo and its coverage, for a little flight time). Where
that cannot be done (the stretched spline breaks a limit, or the search's own segments are
flown), planner.mission.legs flies through a viewpoint that comes too early without a photo and
does not count its coverage; planner.yardstick.evaluate.check_plan refuses any plan that still
has two photos of one vehicle closer than the interval.

Mid-segment captures (``mid_captures``; our choice, the paper captures at viewpoints only). The
vehicle flies through a viewpoint every 2-5 s, while the camera can take a photo every
``min_capture_interval_s`` (2 s: the Phantom 4 RTK's shortest timed-shot interval). Inside every
refit segment long enough, photos are added at evenly spaced times at least that interval from
every other capture, with the heading the yaw row has there and the gimbal pitch of the camera's
set that contributes most (c, eq. 15, on the state with the segment's viewpoints committed),
when c >= ``mid_capture_min_c`` * c_ref; with the capture-gain rule on (default,
planner.recon.capture_gain) the pitch of the largest marginal gain, when that gain is worth a photo.
They cost no energy or time and were the largest single gain in coverage per metre flown
(castle: 92 % coverage at 13 km instead of 21 km).

Smoothing (``smooth_iterations``, default 0 = off): Laplacian smoothing of the interior knots,
each kept within ``smooth_max_shift_m`` of its lattice point, the unsmoothed knots tried next.
Measured (castle): it did not lower J per metre (the smoothed knots come closer together and the
allocation then flies them at the same limits), so it is off; kept as an option.

All captures are committed to the ReconState at their actual positions on the spline, so the
coverage the planner counts is the coverage of the captures it writes.
"""

from __future__ import annotations

import bisect
import logging
import math
from typing import Any

import numpy as np

from planner.arrays import FloatArray
from planner.params import PlannerParams, VehicleLimits
from planner.recon.capture_gain import capture_gain, gain_rule_on
from planner.search.kernels import Keepout, Timeline, jerk_energy, stop_segments
from planner.search.search_types import Step
from planner.traj.capture_spacing import interval_clear, space_capture_knots
from planner.traj.trajectory import PiecewiseQuintic, reference_jerk_energy

log = logging.getLogger(__name__)


def refit_limits(params: PlannerParams, v0: FloatArray | None = None,
                 fraction: float | None = None) -> VehicleLimits:
    """Limits of the refit's time allocation: speeds (not accelerations or yaw rate) scaled by
    ``fraction`` (default ``refit_speed_fraction``; jerk energy falls about as speed^5, so a
    slightly slower, smooth flight is much cheaper in J), raised when needed so that the start
    velocity v0 (3,) is within them (2 % margin; never above the vehicle limits)."""
    f = params.search.refit_speed_fraction if fraction is None else fraction
    lim = params.limits
    if v0 is not None:
        need = max(math.hypot(float(v0[0]), float(v0[1])) / lim.v_xy_mps,
                   max(float(v0[2]), 0.0) / lim.v_up_mps, max(-float(v0[2]), 0.0) / lim.v_down_mps)
        f = min(1.0, max(f, 1.02 * need))
    return lim.model_copy(update={"v_xy_mps": lim.v_xy_mps * f, "v_up_mps": lim.v_up_mps * f,
                                  "v_down_mps": lim.v_down_mps * f})


def smooth_knots(pts: FloatArray, iterations: int, max_shift_m: float) -> FloatArray:
    """Laplacian smoothing of a knot chain (n, 3) with fixed ends, every knot kept within
    max_shift_m of its original position (see the module docstring). -> (n, 3)."""
    P = np.asarray(pts, dtype=np.float64)
    Q = P.copy()
    if len(P) < 3 or iterations <= 0 or max_shift_m <= 0:
        return Q
    for _ in range(iterations):
        Q[1:-1] += 0.5 * (0.5 * (Q[:-2] + Q[2:]) - Q[1:-1])
        d = Q - P
        n = np.linalg.norm(d, axis=1)
        Q = P + d * np.minimum(1.0, max_shift_m / np.maximum(n, 1e-12))[:, None]
    return Q


def price_time(fit: PiecewiseQuintic, knots: FloatArray, yaws: FloatArray, v0: FloatArray,
               rho_si: float, max_stretch: float, limits: VehicleLimits,
               v_end: FloatArray | None = None, iterations: int = 4) -> PiecewiseQuintic:
    """Re-time a fitted spline to lower J + rho * duration (see the module docstring): segments
    whose energy is high for their time are stretched by ``(5 J_k / (rho T_k))^(1/6)`` (the
    optimum of an isolated segment, J_k ~ T_k^-5), clipped to [1, 1.6] per pass and to
    ``max_stretch`` of the allocation's time overall; a pass is kept only when it lowers the
    total cost and stays within ``limits`` (exact check). rho_si in m^2/s^6."""
    from planner.traj.trajectory import TrajectoryLimitError, min_jerk_through

    if rho_si <= 0 or max_stretch <= 1.0:
        return fit
    T0 = np.asarray(fit.T_s, dtype=np.float64)
    t_start = float(fit.t0_s[0])
    best, T = fit, T0.copy()
    cost = best.jerk_energy() + rho_si * float(T.sum())
    for _ in range(iterations):
        jk = jerk_energy(np.asarray(best.coeffs)[:, :3, :], T)
        f = np.clip((5.0 * jk / (rho_si * T)) ** (1.0 / 6.0), 1.0, 1.6)
        if float(f.max()) < 1.02:
            break
        Tn = np.minimum(T * f, T0 * max_stretch)
        knots_t = t_start + np.concatenate([[0.0], np.cumsum(Tn)])
        try:
            cand = min_jerk_through(knots, knots_t, v0, np.zeros(3), v_end, (0, 0, 0),
                                    yaw_rad=yaws)
        except (TrajectoryLimitError, ValueError):
            break
        c = cand.jerk_energy() + rho_si * float(Tn.sum())
        if c >= cost or cand.check_limits(limits):
            break
        best, T, cost = cand, Tn, c
    return best


def _fit(tr: Any, knots: FloatArray, yaws: FloatArray, v_end: FloatArray | None, frac: float,
         prep: Any) -> PiecewiseQuintic | None:
    """One minimum-jerk fit from the track's end state, re-timed (``price_time``); None when
    the time allocation fails."""
    from planner.traj.trajectory import TrajectoryLimitError, min_jerk_through

    sp = prep.params.search
    lim = refit_limits(prep.params, tr.vel, frac)
    try:
        fit = min_jerk_through(knots, None, tr.vel, np.zeros(3), v_end, (0, 0, 0), lim,
                               yaw_rad=yaws, t_start_s=tr.t_end)
    except (TrajectoryLimitError, ValueError) as err:
        log.debug("refit: time allocation failed (%s)", err)
        return None
    rho = sp.time_price_jref_per_s * reference_jerk_energy(prep.params.limits)
    fit = price_time(fit, knots, yaws, tr.vel, rho, sp.time_price_max_stretch, lim, v_end)
    photos = tr.photo_times_s()  # the photo before a re-plan's track included
    t_prev = photos[-1] if photos else None
    return space_capture_knots(fit, knots, yaws, tr.vel, v_end, t_prev,
                               sp.min_capture_interval_s, lim)


def prefix_lengths(n: int, shortest: int) -> list[int]:
    """Prefix lengths of a path of n steps to try, longest first: all of it, then 3/4, 1/2, 1/4
    (each at least ``shortest``, no length twice). Used by ``refit`` and by the hover-safe cut
    (planner.mission.legs)."""
    return [k for k in dict.fromkeys([n, *(int(n * f) for f in (0.75, 0.5, 0.25))])
            if k >= shortest or k == n]


def refit(tr: Any, steps: list[Step], prep: Any, others: list[Timeline],
          kos: list[Keepout]) -> list[tuple[Any, ...]] | None:
    """The smoothed (else plain) minimum-jerk refit of ``steps`` from the end state of the track
    ``tr`` (planner.mission.track.Track), or of its longest safe prefix (see the module
    docstring), or None. Returns per refitted step (coeffs (3, 6), T, end position, end
    velocity, yaw row (6,)); the caller keeps the search's own segments for the rest."""
    sp = prep.params.search
    safety = prep.search.safety
    pts = np.vstack([tr.pos, *[st.end_pos for st in steps]])
    caps = [st.yaw_rad if st.cand >= 0 and st.yaw_rad is not None else math.nan for st in steps]
    first = next((y for y in caps if math.isfinite(y)), 0.0)
    yaws = np.array([first if tr.yaw_cont is None else tr.yaw_cont, *caps])
    for n in prefix_lengths(len(steps), 2):
        whole = n == len(steps)
        # a prefix ends in the search's own state at its last node, where the raw rest goes on
        v_end = None if whole else np.asarray(steps[n - 1].end_vel, dtype=np.float64)
        knot_sets = [smooth_knots(pts[:n + 1], sp.smooth_iterations, sp.smooth_max_shift_m)]
        if sp.smooth_iterations > 0 and n >= 2:
            knot_sets.append(pts[:n + 1])
        # the refit's own speeds first; then the full limits (another timing may pass others)
        for frac in (sp.refit_speed_fraction, 1.0):
            for knots in knot_sets:
                fit = _fit(tr, knots, yaws[:n + 1], v_end, frac, prep)
                if fit is None:
                    continue
                co = np.asarray(fit.coeffs)[:, :3, :]
                T = np.asarray(fit.T_s)
                ends = fit.t0_s + fit.T_s
                if not safety.check(co, T, np.asarray(fit.t0_s), others, kos)[0].all():
                    log.debug("refit of %d steps: unsafe", n)
                    continue
                if not _rest_safe(steps[n:], float(ends[-1]), knots[-1],
                                  fit.derivative(ends[-1], 1), prep, others, kos):
                    log.debug("refit of %d steps: no safe stop after it", n)
                    continue
                yrows = np.asarray(fit.coeffs)[:, 3, :]
                return [(co[k], float(T[k]), fit.position(ends[k]), fit.derivative(ends[k], 1),
                         yrows[k]) for k in range(len(T))]
    return None


def _rest_safe(rest: list[Step], t0_s: float, end_pos: FloatArray, end_vel: FloatArray,
               prep: Any, others: list[Timeline], kos: list[Keepout]) -> bool:
    """After a refit ending at t0_s: the search's remaining steps, shifted to start then, and the
    braking leg at the very end are safe."""
    safety = prep.search.safety
    if rest:
        co = np.stack([st.coeffs for st in rest])
        T = np.array([st.T_s for st in rest])
        t0 = t0_s + np.concatenate([[0.0], np.cumsum(T)[:-1]])
        if not safety.check(co, T, t0, others, kos)[0].all():
            return False
        t0_s = float(t0[-1] + T[-1])
        end_pos, end_vel = rest[-1].end_pos, rest[-1].end_vel
    sc, sT = stop_segments(np.asarray(end_pos)[None, :], np.asarray(end_vel)[None, :],
                           prep.params.limits)
    return bool(safety.check(sc, sT, t0_s, others, kos)[0][0])


def _mid_times(tr: Any, first_segment: int, gap_s: float) -> list[tuple[int, float, float]]:
    """(segment, tau, t) of every evenly spaced mid-segment time (``mid_captures``), in order."""
    out = []
    for k in range(first_segment, tr.n_segments()):
        t0, T = float(tr.t0[k]), float(tr.T[k])
        m = int(T // gap_s) - 1
        if tr.yaw_rows[k] is None or m < 1:
            continue
        for j in range(1, m + 1):
            tau = T * j / (m + 1)
            out.append((k, tau, t0 + tau))
    return out


def mid_captures(tr: Any, first_segment: int, prep: Any, batch: bool = True) -> int:
    """Extra captures inside the refit segments from ``first_segment`` on (see the module
    docstring): at evenly spaced times at least ``min_capture_interval_s`` from every other
    capture, with the heading the yaw row has there and the gimbal pitch of the camera's set
    that contributes most; committed when c >= ``mid_capture_min_c`` * c_ref. Returns the count.
    batch: ray-cast the visibility of every position that may be asked (those clear of the
    photos before any is added: an added photo only takes times away) in one
    ``Visibility.prefetch`` first, the same sets for less overhead; False: one at a time (the
    same captures, tested)."""
    sp = prep.params.search
    if not sp.mid_captures:
        return 0
    gap = sp.min_capture_interval_s
    pitches = np.radians(np.asarray(prep.params.camera.pitch_set_deg, dtype=np.float64))
    times = sorted(tr.photo_times_s())
    added = 0
    todo = [(k, tau, t, np.polynomial.polynomial.polyval(tau, np.asarray(tr.coeffs[k]).T))
            for k, tau, t in _mid_times(tr, first_segment, gap) if interval_clear(times, t, gap)]
    vis = getattr(prep.recon, "visibility", None)
    if batch and len(todo) > 1 and vis is not None and hasattr(vis, "prefetch"):
        vis.prefetch(np.array([p for *_, p in todo]))
    for k, tau, t, pos in todo:
        row = tr.yaw_rows[k]
        if not interval_clear(times, t, gap):
            continue
        yaw = float(np.polynomial.polynomial.polyval(tau, row))
        if gain_rule_on(prep):  # the submodular gain decides (planner.recon.capture_gain)
            c = [capture_gain(prep, pos, yaw, float(p)) for p in pitches]
            b = int(np.argmax(c))
            if c[b] < sp.capture_min_gain:
                continue
        else:
            c = [prep.recon.contribution(pos, yaw, float(p)) for p in pitches]
            b = int(np.argmax(c))
            if c[b] < sp.mid_capture_min_c * prep.c_ref:
                continue
        prep.recon.commit(pos, yaw, float(pitches[b]))
        tr.insert_capture(t, pos, yaw, float(pitches[b]))
        bisect.insort(times, t)
        added += 1
    return added


__all__ = ["mid_captures", "prefix_lengths", "price_time", "refit", "refit_limits",
           "smooth_knots"]
