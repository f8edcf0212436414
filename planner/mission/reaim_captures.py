"""Re-aiming the camera after planning (issue 13, part 2: "no more photos than TSP").

The search fixes where each vehicle flies; the photos are then a choice along those paths. This
pass chooses them again, as a greedy set cover over (time on the flown trajectory x gimbal
pitch), on the planner's own surface samples (never the held-out ones of
planner.yardstick.holdout): the positions and the trajectories stay as planned, so mission
time, length and energy do not change; only the trigger times and the gimbal pitch per photo do.

Candidates, per vehicle: the planned photos, plus, at every planned photo time and every
``reaim_dt_s`` along the trajectory (from ``reaim_dt_s`` after its start to ``reaim_dt_s``
before its end), one photo per gimbal pitch of the grid: the camera's ``pitch_set_deg`` and
every ``reaim_pitch_step_deg`` from ``gimbal_pitch_min_deg`` to ``gimbal_pitch_max_deg``
(the gimbal's range, CameraParams). The heading of a candidate is the trajectory's yaw at its
time: the plan check (planner.yardstick.evaluate) requires a photo at the trajectory's heading
(1 deg), the setpoint stream flies that yaw row, and the gimbal is commanded in yaw-follow mode
with a pitch only (fleet.link.camera ``point``), so the heading cannot be re-aimed without
changing the trajectory's yaw row. That was tried at commit 92fff8f (a new yaw row turning rest
to rest between the chosen photos within the yaw-rate limit, positions unchanged; candidates at
0 / +-30 / +-60 deg from the planned heading): on castle it chose no fewer photos (841 against
842 after pruning, at 91.2 against 91.4 % held-out coverage) for 4x the CPU, and was removed.
The gimbal: consecutive photos of a vehicle are >= 2 s apart and the gimbal is pointed 1 s
before each, so any change within its range (90 deg) fits the 90 deg/s of the simulated gimbal
(fleet.sim.camera) and of the Phantom 4 RTK's (its largest controllable tilt speed).

Selection: lazy greedy (planner.mission.lazy_greedy) by the marginal gain of the capture-gain
rule (``ReconState.marginal_gain``, the rise of sum min(h', keep_h) plus k7 per point never
seen; keep_h as planner.mission.prune_captures), each pick committed. The gains are computed
per position for all its pitches at once and kept between evaluations, each brought up to date
with the pair terms of the observations stored since (planner.mission.reaim_gains, tested
equal to ``marginal_gain``): the same picks as one ``marginal_gain`` call per candidate, for
about a third of the CPU (castle 2026-12-24: 883 photos from 47,333 candidates either way,
~17 s instead of ~50 s at load ~12). A pick blocks every other
candidate of its vehicle closer than ``min_capture_interval_s`` in time (the camera's shortest
interval; the gimbal is pointed ``gimbal_lead_s`` = 1 s before a capture, within that
interval). It stops once the selection holds at least the planned photos' share of samples at
h' >= good_h *and* their sum of min(h', keep_h) (or when no candidate gains anything); with
``prune_group_floor`` (and the labels given) also every surface group's count at h' >= good_h at
min(the planned photos', floor x its size) (planner.mission.group_floor; not with
``reaim_stop_fraction``, whose stop is the guard half's alone). The caller then runs the pruning
pass (planner.mission.prune_captures) on the result, as on the planned photos.
``reaim_pitch_set_only``: the candidates' pitches are ``pitch_set_deg`` alone (no grid).

Array contracts: trajectories with ``position(t)`` (3,) metres ENU, ``yaw(t)`` radians
clockwise from north, ``start_s`` / ``duration_s``; captures as planner.io.planfile.Capture.
"""

from __future__ import annotations

import bisect
import logging
import math
import time
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from planner.arrays import FloatArray, IntArray
from planner.io.planfile import Capture
from planner.mission.lazy_greedy import lazy_greedy
from planner.mission.reaim_gains import GroupGains, fov_masks, group_bases
from planner.params import CameraParams, ReconParams, SearchParams
from planner.recon.camera import Camera
from planner.recon.heuristic import h_prime_of
from planner.recon.reconstructability import ReconState
from planner.recon.visibility import SampleSet, Visibility
from planner.traj.capture_spacing import interval_clear

log = logging.getLogger(__name__)

_EPS_T_S = 1e-6  # float slack of the interval comparison
_EPS_GAIN = 1e-9


@dataclass(frozen=True)
class ReaimReport:
    """What the pass did: photos in / out, candidates offered, the planned photos' share of
    samples at h' >= good_h and sum min(h', keep_h), the selection's, and the pass's CPU time
    (``time.process_time``, seconds)."""

    n_before: int
    n_after: int
    n_candidates: int
    coverage_before: float
    coverage_after: float
    quality_before: float
    quality_after: float
    cpu_s: float

    def to_dict(self) -> dict[str, object]:
        return asdict(self)


def pitch_grid_rad(camera: CameraParams, step_deg: float) -> FloatArray:
    """(k,) gimbal pitches of the candidates, radians, ascending: ``pitch_set_deg`` and every
    ``step_deg`` from the gimbal's lowest pitch up to its highest (both within the range)."""
    if not step_deg > 0:
        raise ValueError(f"pitch step must be > 0 deg, got {step_deg!r}")
    lo, hi = camera.gimbal_pitch_min_deg, camera.gimbal_pitch_max_deg
    grid = np.arange(lo, hi + 1e-9, step_deg)
    deg = np.unique(np.round(np.concatenate([grid, np.asarray(camera.pitch_set_deg)]), 9))
    return np.asarray(np.radians(deg[(deg >= lo) & (deg <= hi)]), dtype=np.float64)


def candidate_times(traj: Any, captures: list[Capture], dt_s: float) -> FloatArray:
    """(m,) candidate times of one vehicle, ascending, unique: its photo times and every dt_s
    from start + dt_s to end - dt_s."""
    if not dt_s > 0:
        raise ValueError(f"reaim_dt_s must be > 0, got {dt_s!r}")
    t0, t1 = float(traj.start_s), float(traj.duration_s)
    grid = np.arange(t0 + dt_s, t1 - dt_s + _EPS_T_S, dt_s)
    return np.unique(np.concatenate([grid, [c.t_s for c in captures]]))


def capped_h_sum(recon: ReconState, keep_h: float) -> float:
    """sum over the samples of min(h', keep_h): what the capture-gain rule maximises."""
    return float(np.minimum(h_prime_of(recon.h, recon.params), keep_h).sum())


def _fresh(samples: SampleSet, camera: Camera, visibility: Visibility,
           params: ReconParams, caps: list[Capture]) -> ReconState:
    rs = ReconState(samples, camera, visibility, params)
    for c in caps:
        rs.commit(np.asarray(c.pos_enu, dtype=np.float64), c.yaw_rad, c.gimbal_pitch_rad)
    return rs


def reaim_captures(trajectories: list[Any], vehicles: list[list[Capture]], samples: SampleSet,
                   camera: Camera, visibility: Visibility, recon: ReconParams,
                   search: SearchParams, labels: IntArray | None = None
                   ) -> tuple[list[list[Capture]], ReaimReport]:
    """The photos of every vehicle (time order) chosen again along its trajectory (see the
    module docstring) and the pass's report. trajectories[i] is vehicle i's flown trajectory
    (unchanged), vehicles[i] its planned photos; visibility: the planner's samples (never
    held-out). labels: (n_samples,) int, each sample's surface group (-1: none) for
    ``search.prune_group_floor`` (None: no group floors)."""
    from planner.mission.group_floor import group_floor
    from planner.mission.prune_captures import guard_half, keep_level_h

    if len(trajectories) != len(vehicles):
        raise ValueError("reaim_captures: one trajectory per vehicle's photo list")
    cpu0_s = time.process_time()
    keep_h = keep_level_h(search, recon)
    flat = [c for caps in vehicles for c in caps]
    pitches = (np.radians(np.unique(np.asarray(camera.params.pitch_set_deg, dtype=np.float64)))
               if search.reaim_pitch_set_only
               else pitch_grid_rad(camera.params, search.reaim_pitch_step_deg))
    groups = [(vi, float(t), np.asarray(tr.position(float(t)), dtype=np.float64),
               float(tr.yaw(float(t))))
              for vi, (tr, caps) in enumerate(zip(trajectories, vehicles, strict=True))
              for t in candidate_times(tr, caps, search.reaim_dt_s)]
    n_k = pitches.size
    positions = np.unique(np.array([g[2] for g in groups]), axis=0)
    visibility.cache_size = max(visibility.cache_size, len(positions) + 1)
    visibility.prefetch(positions)  # the planned photos' positions are among them
    ref = _fresh(samples, camera, visibility, recon, flat)
    cov0, q0 = ref.coverage_fraction(), capped_h_sum(ref, keep_h)
    # the group floors: every group back at min(the planned photos' count, floor x size)
    grp = group_floor(labels, ref.h_prime >= recon.good_h, search.prune_group_floor)
    del ref
    fwd, right, up = group_bases(np.array([g[3] for g in groups]), pitches)
    # each group's rows and pitch masks; the empty state: a candidate gains k7 per point it
    # sees (no pair yet)
    stop_at = search.reaim_stop_fraction
    guard = guard_half(visibility.n_samples)  # "reaim_stop_fraction": the split pass's halves
    n_stop = math.ceil((stop_at or 0.0) * int(np.count_nonzero(guard)))
    cache = [GroupGains(vs, fov_masks(camera, vs, (fwd[gi], right[gi], up[gi]))
                        & (True if stop_at is None else ~guard[vs.indices][None, :]), keep_h)
             for gi, vs in enumerate(visibility.view_set(g[2]) for g in groups)]
    first = [float(recon.k7 * s) for gg in cache for s in gg.n_seen()]
    state = ReconState(samples, camera, visibility, recon)
    fresh: dict[int, tuple[int, FloatArray]] = {}  # group -> (commits when scored, gains)

    def gains(gi: int) -> FloatArray:
        hit = fresh.get(gi)
        if hit is not None and hit[0] == state.n_views:
            return hit[1]
        g = cache[gi].gains(state)
        fresh[gi] = (state.n_views, g)
        return g

    chosen: list[list[float]] = [[] for _ in vehicles]  # photo times, ascending
    out: list[list[Capture]] = [[] for _ in vehicles]

    def blocked(k: int) -> bool:
        vi, t = groups[k // n_k][:2]
        return not interval_clear(chosen[vi], t, search.min_capture_interval_s)

    def take(k: int) -> bool:
        gi, j = divmod(k, n_k)
        vi, t, pos, yaw = groups[gi]
        c = Capture(t, pos.copy(), yaw, float(pitches[j]))
        state.commit(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad)
        bisect.insort(chosen[vi], t)
        out[vi].append(c)
        if stop_at is not None:  # the guard half's share, the gains on the other half only
            return int(np.count_nonzero(guard & (state.h_prime >= recon.good_h))) >= n_stop
        return (state.coverage_fraction() >= cov0 and capped_h_sum(state, keep_h) >= q0
                and (grp is None or grp.reached(state.h_prime >= recon.good_h)))

    lazy_greedy(first, lambda k: float(gains(k // n_k)[k % n_k]), take, blocked, _EPS_GAIN)
    for caps in out:
        caps.sort(key=lambda c: c.t_s)
    rep = ReaimReport(len(flat), sum(len(c) for c in out), len(groups) * n_k, cov0,
                      state.coverage_fraction(), q0, capped_h_sum(state, keep_h),
                      time.process_time() - cpu0_s)
    log.info("capture re-aiming: %d -> %d photos from %d candidates (coverage %.4f -> %.4f), "
             "%.1f s CPU", rep.n_before, rep.n_after, rep.n_candidates, cov0,
             rep.coverage_after, rep.cpu_s)
    return out, rep


def interval_ok(captures: list[Capture], min_interval_s: float) -> bool:
    """True when no two photos of one vehicle (time order) are closer than min_interval_s."""
    t = np.sort(np.array([c.t_s for c in captures], dtype=np.float64))
    return bool(t.size < 2 or float(np.min(np.diff(t))) >= min_interval_s - _EPS_T_S)


__all__ = [
    "ReaimReport",
    "candidate_times",
    "capped_h_sum",
    "interval_ok",
    "pitch_grid_rad",
    "reaim_captures",
]
