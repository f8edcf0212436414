"""No surface group left unseen: the stop test and tasks per surface group (not in the paper).

The groups are planner.recon.surface_groups' (one building x one orientation: up, down, wall
sectors). With ``ReconParams.group_stop`` the planner's outer loop (planner.mission.outer_loop)
stops on coverage only when, besides the paper's global test, every *required* group has at
least ``target_fraction - group_coverage_slack`` (80 % by default) of its samples at
h' >= good_h. A group is required when it has at least ``group_min_samples`` samples and is
neither

- **unreachable**: the share of its samples that ``group_reach_min_views`` usable candidate
  viewpoints see (planner.recon.surface_groups.reachable_share) is below its target, checked
  once before the rounds: no plan could cover it, so it is reported, not chased; nor
- **stalled**: it was given tasks in ``group_stall_rounds`` consecutive rounds and its coverage
  did not rise (what the candidates can see, the searches could not reach).

Tasks: while the global test holds and some required group is short, a round's tasks are not
the loss map's but one per short group, worst covered first (ties: the larger group), at most
N_t. A group's standoff point lies ``RlmParams.group_task_standoff_m`` (12 m) from the
loss-weighted centroid of its samples below good_h, along their mean normal (a roof's is above
it, so the camera looks down at it within its pitch set; a wall's in front of it,
``task_height_offset_m`` higher since the camera looks down), its height clipped to the
candidates' range. The task itself is the exit of a straight pass over the standoff point in the
direction its vehicle comes from (planner.mission.group_pass, which says why not a ring of tasks
around it: the search cannot turn back, and looped around the scene). The search climbs to it and
counts it reached within ``z_tol_m`` of it vertically (one lattice spacing) and within the
standoff horizontally (not the paper's d_end, 30 m, from which a vehicle at the roof's height but
beside the tower counts as there without looking at the roof).
In such a round a capture needs a marginal gain of ``group_capture_min_gain`` c_ref (0.05)
instead of ``capture_min_gain`` (0.25): a view of a surface no pair sees yet gains only k7 per
point (eq. 15's coverage term), 0.08 c_ref for demo's tower roof, so with the usual threshold
the searches reached the roof task and took no photo of it (measured: the roof stayed at h'
0.1 after two rounds). The round's tasks are not allocated by the PSO (whose fitness does not
see the vehicles' mission times: measured, it gave the roof task to the vehicle whose plan ended
last, +49 % max mission time) but to the vehicle that would arrive first (``assign_earliest``).
Before the global test holds the loss map's tasks and the usual
parameters are used unchanged, so the rule only adds rounds at the end.

``report`` gives every group's coverage and status for the plan's metrics
(``surface_groups``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray, IntArray
from planner.mission.group_pass import pass_exits
from planner.params import PlannerParams
from planner.recon.occlusion import Occlusion
from planner.recon.surface_groups import UP, SurfaceGroups, reachable_share, surface_groups
from planner.recon.visibility import counted_cos_min, counted_range_m

log = logging.getLogger(__name__)

_PROGRESS_EPS = 0.05  # h': a group progressed when its mean min(h', good_h) rose by more
REQUIRED, SMALL, UNREACHABLE, STALLED = "required", "small", "unreachable", "stalled"


@dataclass
class GroupRule:
    """The rule of the module docstring for one planning run. groups: the surface groups;
    reach: (G,) reachable share (NaN: not computed, a small group); status: (G,) one of
    REQUIRED, SMALL, UNREACHABLE, STALLED; z_range_m: the candidates' heights; z_tol_m: how
    close in height a search must come to a group task."""

    groups: SurfaceGroups
    samples: Any
    params: PlannerParams
    reach: FloatArray
    status: list[str]
    z_range_m: tuple[float, float]
    z_tol_m: float
    strikes: IntArray = field(init=False)
    _task_group: IntArray = field(init=False)  # group of each task of the current round
    _last_tasks: FloatArray = field(init=False)  # the current round's standoff points (k, 3)
    _last_normals: FloatArray = field(init=False)  # their groups' mean normals (k, 3)
    _tasked: dict[int, float] = field(init=False, default_factory=dict)  # searched: progress

    def __post_init__(self) -> None:
        self.strikes = np.zeros(self.groups.n_groups, dtype=np.int64)
        self._task_group = np.zeros(0, dtype=np.int64)
        self._last_tasks = np.zeros((0, 3))
        self._last_normals = np.zeros((0, 3))

    def progress(self, h_prime: ArrayLike) -> FloatArray:
        """(G,) mean of min(h', good_h) over each group's samples: rises with any h' below
        good_h, so a round that only starts a group's pairs counts as progress."""
        hp = np.minimum(np.asarray(h_prime, dtype=np.float64), self.params.recon.good_h)
        lab = self.groups.label
        inside = lab >= 0
        tot = np.bincount(lab[inside], weights=hp[inside], minlength=self.groups.n_groups)
        return np.asarray(tot / np.maximum(self.groups.size, 1), dtype=np.float64)

    @property
    def target(self) -> float:
        """The per-group coverage target."""
        rp = self.params.recon
        return max(0.0, rp.target_fraction - rp.group_coverage_slack)

    @property
    def d_end_m(self) -> float:
        """A group task counts reached within this horizontally (the standoff)."""
        return float(self.params.rlm.group_task_standoff_m)

    def round_params(self) -> PlannerParams:
        """The parameters of a round of group tasks: ``capture_min_gain`` lowered to
        ``group_capture_min_gain`` (module docstring)."""
        sp = self.params.search
        low = min(sp.capture_min_gain, self.params.recon.group_capture_min_gain)
        return self.params.model_copy(update={"search": sp.model_copy(
            update={"capture_min_gain": low})})

    def coverage(self, h_prime: ArrayLike) -> FloatArray:
        return self.groups.coverage(h_prime, self.params.recon.good_h)

    def short(self, h_prime: ArrayLike) -> IntArray:
        """Required groups below the target, worst covered first (ties: larger first)."""
        cov = self.coverage(h_prime)
        req = np.array([s == REQUIRED for s in self.status], dtype=bool)
        g = np.flatnonzero(req & (cov < self.target))
        return g[np.lexsort((-self.groups.size[g], cov[g]))]

    def satisfied(self, h_prime: ArrayLike) -> bool:
        return len(self.short(h_prime)) == 0

    def tasks(self, h_prime: ArrayLike, n_tasks: int) -> tuple[FloatArray, IntArray]:
        """(standoff points (k, 3) metres ENU, groups (k,)): one per short group, worst first, at
        most n_tasks groups (module docstring; ``assign`` turns them into the vehicles' pass
        exits). Remembers the groups for ``searched``."""
        hp = np.asarray(h_prime, dtype=np.float64)
        rp, rlm = self.params.recon, self.params.rlm
        pts = np.asarray(self.samples.points, dtype=np.float64)
        nrm = np.asarray(self.samples.normals, dtype=np.float64)
        chosen = self.short(hp)[:n_tasks]
        out = np.zeros((len(chosen), 3))
        normals = np.zeros((len(chosen), 3))
        lo, hi = self.z_range_m
        for t, g in enumerate(chosen):
            idx = self.groups.members(int(g))
            idx = idx[hp[idx] < rp.good_h]
            w = np.clip(rp.h_max - hp[idx], 0.0, None)
            centre = np.sum(w[:, None] * pts[idx], axis=0) / np.sum(w)
            n_mean = np.sum(w[:, None] * nrm[idx], axis=0)
            n_mean /= max(float(np.linalg.norm(n_mean)), 1e-9)
            pos = centre + rlm.group_task_standoff_m * n_mean
            if self.groups.orientation[g] > UP:  # walls (and eaves): the camera looks down
                pos[2] += rlm.task_height_offset_m
            pos[2] = np.clip(pos[2], lo, hi)
            out[t], normals[t] = pos, n_mean
        self._task_group = np.asarray(chosen, dtype=np.int64)
        self._last_tasks, self._last_normals = out.copy(), normals
        self._tasked = {}
        return out, self._task_group.copy()

    def start_round(self, h_prime: ArrayLike, n_tasks: int) -> tuple[FloatArray, PlannerParams]:
        """A round of group tasks: its standoff points (k, 3) metres ENU (``tasks``) and its
        ``round_params``."""
        return self.tasks(h_prime, n_tasks)[0], self.round_params()

    def assign(self, starts_xyz: ArrayLike, t_end_s: ArrayLike,
               speed_mps: float) -> tuple[list[list[int]], FloatArray]:
        """(the vehicles' task sequences, the tasks (k, 3) metres ENU) for this round: each
        standoff point of ``tasks`` to the vehicle that would arrive first (``assign_earliest``),
        then moved to the exit of that vehicle's pass over it (planner.mission.group_pass)."""
        seqs = assign_earliest(self._last_tasks, self._task_group, starts_xyz, t_end_s,
                               speed_mps, self.params.recon.group_service_s)
        length = self.params.rlm.group_pass_factor * self.params.rlm.group_task_standoff_m
        exits = pass_exits(self._last_tasks, self._last_normals, seqs, starts_xyz, length)
        return seqs, exits

    def searched(self, task: int, h_prime: ArrayLike) -> None:
        """Task ``task`` of this round's ``tasks`` is about to be searched (h_prime: before)."""
        g = int(self._task_group[task])
        if g not in self._tasked:
            self._tasked[g] = float(self.progress(h_prime)[g])

    def end_round(self, h_prime: ArrayLike) -> None:
        """After a round with group tasks: a group whose task was searched and whose
        ``progress`` did not rise gets a strike; ``group_stall_rounds`` consecutive strikes mark
        it STALLED (a task the round's balance rule dropped before its search is no strike)."""
        cov, prog = self.coverage(h_prime), self.progress(h_prime)
        for g, before in self._tasked.items():
            if prog[g] > before + _PROGRESS_EPS:
                self.strikes[g] = 0
                continue
            self.strikes[g] += 1
            if self.strikes[g] >= self.params.recon.group_stall_rounds:
                self.status[g] = STALLED
                log.info("surface group %s stalled at %.1f %% (target %.0f %%): no longer "
                         "required", self.groups.name[g], 100 * cov[g], 100 * self.target)
        self._tasked = {}

    def report(self, h_prime: ArrayLike) -> list[dict[str, Any]]:
        """Every group: name, building, orientation, samples, coverage, reachable share,
        status (plan metrics ``surface_groups``)."""
        cov = self.coverage(h_prime)
        g = self.groups
        return [{"name": g.name[k], "building": int(g.building[k]),
                 "samples": int(g.size[k]), "coverage": round(float(cov[k]), 4),
                 "reachable": None if np.isnan(self.reach[k]) else round(float(self.reach[k]), 4),
                 "status": self.status[k]} for k in range(g.n_groups)]


def assign_earliest(tasks_xyz: ArrayLike, task_group: ArrayLike, starts_xyz: ArrayLike,
                    t_end_s: ArrayLike, speed_mps: float, service_s: float = 0.0
                    ) -> list[list[int]]:
    """Task sequences for a round of group tasks (module docstring): each group's tasks, in
    order (worst group first), go to one vehicle, the one that would arrive first at the
    group's first task, t_end + straight distance / speed_mps, which then starts from its last
    task at that time plus the length between its tasks / speed_mps plus ``service_s`` per task
    (``recon.group_service_s``). tasks_xyz (k, 3), starts_xyz (n, 3) metres ENU; task_group
    (k,) group of each task (a group's tasks adjacent); t_end_s (n,) plan ends."""
    tasks = np.asarray(tasks_xyz, dtype=np.float64)
    tg = np.asarray(task_group)
    pos = np.array(starts_xyz, dtype=np.float64)
    t = np.array(t_end_s, dtype=np.float64)
    seqs: list[list[int]] = [[] for _ in range(len(pos))]
    cuts = np.flatnonzero(np.diff(tg)) + 1
    for block in np.split(np.arange(len(tasks)), cuts):
        if block.size == 0:
            continue
        arrive = t + np.linalg.norm(pos - tasks[block[0]], axis=1) / speed_mps
        v = int(np.argmin(arrive))
        seqs[v].extend(int(i) for i in block)
        legs = np.linalg.norm(np.diff(tasks[block], axis=0), axis=1).sum()
        t[v], pos[v] = arrive[v] + legs / speed_mps + service_s * block.size, tasks[block[-1]]
    return seqs


def group_rule(prep: Any, params: PlannerParams, z_tol_m: float) -> GroupRule | None:
    """The rule for a prepared run (planner.mission.prep.Prepared: its usable candidates, the
    search's targets), or None when ``group_stop`` is off or the scene has no building
    surface."""
    if not params.recon.group_stop:
        return None
    cands = np.asarray(prep.candidates, dtype=np.float64)[np.asarray(prep.search.usable)]
    return build_rule(prep.scene, prep.samples, prep.camera, cands, params, z_tol_m)


def build_rule(scene: Any, samples: Any, camera: Any, candidates: ArrayLike,
               params: PlannerParams, z_tol_m: float) -> GroupRule | None:
    """``group_rule`` from its parts: candidates (m, 3) metres ENU, the usable viewpoints;
    None when the scene has no building surface."""
    rp = params.recon
    groups = surface_groups(scene, samples, rp)
    if groups.n_groups == 0:
        return None
    cands = np.asarray(candidates, dtype=np.float64).reshape(-1, 3)
    occ = Occlusion(scene.mesh)
    pts = np.asarray(samples.points, dtype=np.float64)
    nrm = np.asarray(samples.normals, dtype=np.float64)
    # the incidence the planner's visibility counts (ReconParams.count_max_incidence_deg)
    cos_min = counted_cos_min(camera, rp.count_max_incidence_deg)
    range_m = counted_range_m(camera, rp.count_max_distance_m)  # and its range
    reach = np.full(groups.n_groups, np.nan)
    status = [SMALL] * groups.n_groups
    target = max(0.0, rp.target_fraction - rp.group_coverage_slack)
    for g in np.flatnonzero(groups.size >= rp.group_min_samples):
        idx = groups.members(int(g))
        reach[g], _ = reachable_share(pts[idx], nrm[idx], cands, camera, occ,
                                      rp.group_reach_min_views, cos_min, range_m)
        status[g] = REQUIRED if reach[g] >= target else UNREACHABLE
        if status[g] == UNREACHABLE:
            log.info("surface group %s: only %.1f %% of its %d samples reachable (target "
                     "%.0f %%): reported, not required", groups.name[g], 100 * reach[g],
                     groups.size[g], 100 * target)
    cz = cands[:, 2] if len(cands) else np.zeros(1)
    return GroupRule(groups, samples, params, reach, status,
                     (float(cz.min()), float(cz.max())), float(z_tol_m))


__all__ = ["REQUIRED", "SMALL", "STALLED", "UNREACHABLE", "GroupRule", "assign_earliest",
           "build_rule", "group_rule"]
