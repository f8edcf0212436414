"""The hybrid-A* path search of Sui et al. 2023 (section 3.3.2-3.3.3, Algorithm 1, eq. 14-18).

One call of ``PathSearch.search`` extends one vehicle's trajectory from its current end state
towards one task. Nodes are candidate viewpoints (V_candi); every node backtracks to a path whose
continuous trajectory is known exactly: the parent's trajectory plus one quintic segment from the
parent's end state (position, velocity, acceleration) to the node, ending with velocity along the
chord at ``cruise_fraction`` of the speed limit and zero acceleration, or (``hop_model`` "turn",
the default) also at the slower ``turn_speed_levels`` of it, so that a turn towards a task behind
the vehicle is a slow-turn-accelerate, not a wide loop (planner.search.hops; each variant scored
as below). So every path is C2 (position, velocity, acceleration continuous) by
construction and its time allocation respects the vehicle limits (``kernels.fit_segments``).

Expansion of ``v_curr`` (the open-set node of lowest score): ``v_ext = v_curr + d_ext * u`` with u
the unit end tangent of L_curr (the end velocity; at rest: towards the task). With
``level_tangent`` (default; our choice) u is the *horizontal* part of the tangent: a climbing
vehicle would otherwise keep finding its neighbours one lattice level higher, hop after hop, up
to the ceiling of the flight volume (measured on school: all three vehicles ended at 53-58 m,
where most surfaces are beyond d_max). Neighbours are the at most ``neighbours_k`` candidates
nearest v_ext within r_neib (cKDTree), not closed, in a metric whose vertical axis counts
``neighbour_z_scale`` (1.2) times: a level change (5.6 m) is then still a neighbour when it is
nearly straight above or below v_ext, but the same level is preferred, because climbing (2 m/s)
and above all descending (1 m/s) cost far more time than flying level (5 m/s) - with the plain
ball, 70 % of the mission time went to level changes on castle. None there: the radius grows
x1.5, up to 3 times; still none: a direct transit leg (no capture) of up to 2 d_ext towards the
task is tried (with ``roof_view_fraction`` set, each set of neighbours also gets a few at the
column's roof view height: planner.search.roof_views; with ``view_attractor_k`` set, a few at
the not yet visited views of a global greedy selection: planner.search.view_attractors). If
none of these is safe, the same is tried with the plain Euclidean ball (the paper's), then with
the ball half as far ahead (an obstacle between v_curr and v_ext); if that is unsafe too the
node is a dead end. A neighbour whose
extended trajectory L_neib breaks a limit, comes closer than d_clear to the mesh (fast clearance
minus its error bound and a sampling margin), or closer than the planned separation
(``SafetyParams.planned_separation_m``: d_safe plus the flight monitor's pause margin, so that a
nominal flight never pauses; + a sampling margin) to another vehicle at the same time or to
another vehicle's launch column, or from whose end state the
vehicle could not brake to rest safely (``search_support.stop_segments``: so a search never ends
in a dead end), is EXCLUDED (rho2 = inf means
"never chosen", not a multiplication: W can be negative).

Score, lower is better (eq. 18 without rho2):  W = W1 - b2 W2 - b3 W3 with

- W1 = exp(b1 (J(L_pre) - J(L_start)) / J_norm), eq. 14. L_pre = L_neib plus a leg from v_neib to
  the task's horizontal position at v_neib's height, ending at rest. L_start is read as the
  vehicle's trajectory before this search starts, so J(L_pre) - J(L_start) is the energy of the
  extension so far plus the predicted rest of the way: an A*-like g + h in energy. J here is the
  time-normalised jerk energy (search_support: T^5 J per segment, m^2), because SI jerk energy
  falls as segments get slower and would not grow with the distance still to fly; a straight
  rest-to-rest leg of length D costs 720 D^2. J_norm = 720 (w1_norm_factor d_end)^2, so with
  b1 = 9 and the default factor 3 the exponent is (D / d_end)^2 on a straight remaining leg:
  W1 is about e at d_end and grows exponentially with the distance (the paper's reason for the
  exponential: far tasks pull hard), while near the task the contribution terms decide. The
  exponent is clipped at 600 (exp(600) ~ 4e260: no overflow, order kept up to there).
- W2 = mean of c over the viewpoints of the path (eq. 16); W3 = sum of c / (1 + J(L_neib)/J_hop)
  (eq. 17) with J(L_neib) the energy of the extension so far and J_hop = 720 d_ext^2 (one
  rest-to-rest hop); the 1 keeps a straight, nearly jerk-free path from dividing by ~0. c is
  eq. 15 from the ReconState query of the candidate (against the state at the start of this
  search: the planner commits every search's viewpoints before the next search), for the best
  direction of the discrete set whose yaw the vehicle can reach since the previous capture at
  ``yaw_rate_fraction`` of its yaw-rate limit; c is divided by ``c_ref`` (the median best c of a
  fresh scene's candidates, computed once per mission) so that b2 and b3 weigh numbers near 1.
  With ``search_by_gain`` (default; our reading of "viewpoints chosen by the submodular gain")
  c is the candidate's *marginal* gain instead (planner.recon.capture_gain: the rise of
  sum min(h', capture_gain_cap_h) + k7 per new point): eq. 15's share h0 / h h'(h) still rewards
  points that are long covered, so the search kept flying over them (castle, before: a third of
  the photos gained < 0.1 c_ref). Contributions are cached per candidate and dropped only for
  candidates that see a sample a newly committed view sees (exact; planner.search.contributions).

Stop (Algorithm 1): a popped node with at least ``min_views_per_task`` viewpoints within d_end
horizontally of the task.

Layered tasks (a tall scene, planner.recon.tasks3d; not in the paper, whose tasks are horizontal):
a task with a height z_T moves v_ext vertically by (z_T - z) clipped to +-d_ext (neighbours
that climb while the unseen surface is above, descend while it is below), puts P_pre's last
point at z_T instead of v_neib's height (so W1 prices the climb), aims the transit leg at the
task in 3D, and counts the task reached only within ``task_z_tol_m`` of z_T vertically; the
partial-path rule measures 3D distances to the task.

Budget (``max_expansions`` or the wall-clock deadline) exhausted: the
explored path that ends nearest the task is kept if it got at least d_ext nearer than the start
(``reached`` False); otherwise the search fails and the caller skips the task.
"""

from __future__ import annotations

import heapq
import logging
import math
import time

import numpy as np
from scipy.spatial import cKDTree

from planner.arrays import FloatArray, IntArray, row_norms
from planner.params import PlannerParams, SearchParams
from planner.search.contributions import ContributionCache
from planner.search.gain_ahead import GainsAhead
from planner.search.hops import hop_moves
from planner.search.kernels import (
    Keepout,
    Timeline,
    geometric_energy,
    quintic_coeffs,
    stop_segments,
)
from planner.search.roof_views import RoofViews
from planner.search.safety import SafetyChecker
from planner.search.search_types import (
    ClearanceFn,
    ContributionSource,
    SearchResult,
    StartState,
    Step,
    _Nodes,
)
from planner.search.view_attractors import ViewAttractors

log = logging.getLogger(__name__)

#: a target (a view the search may stop at) keeps d_clear by this much more than the limit: a
#: vehicle stopped just at d_clear could not leave by any segment whose guaranteed clearance
#: bound holds, and the validity check's bound lies up to half its resolution below the field.
#: The TSP baseline's views and roadmap nodes keep the same (planner.baselines.tsp, .tsp_route).
TARGET_CLEARANCE_MARGIN_M = 0.5


def _norm(v: FloatArray) -> float:
    """``float(np.linalg.norm(v))`` of a 1-D float64 vector, the same value (numpy computes
    ``sqrt(v.dot(v))`` there too) without its argument handling."""
    return math.sqrt(float(v.dot(v)))


class PathSearch:
    """Algorithm 1 over the candidate viewpoints. See the module docstring.

    candidates: (m, 3) metres ENU; clearance_fn: (n, 3) -> (n,) metres; recon: the ReconState;
    dir_yaw_rad, dir_pitch_rad: (k,) the camera's discrete direction set (order of recon.query).
    """

    def __init__(self, candidates: FloatArray, clearance_fn: ClearanceFn, clearance_error_m: float,
                 recon: ContributionSource, dir_yaw_rad: FloatArray, dir_pitch_rad: FloatArray,
                 params: PlannerParams, d_ext_m: float, r_neib_m: float, c_ref: float) -> None:
        self.cands = np.asarray(candidates, dtype=np.float64)
        # neighbours are found in a metric whose vertical axis is stretched by neighbour_z_scale
        # (see SearchParams): a level change costs time at the climb/descent limits
        self._zs = np.array([1.0, 1.0, params.search.neighbour_z_scale])
        self.tree = cKDTree(self.cands)
        self._trees = [(self.tree, np.ones(3))]
        if params.search.neighbour_z_scale != 1.0:
            self._trees.insert(0, (cKDTree(self.cands * self._zs), self._zs))
        self.dir_yaw = np.asarray(dir_yaw_rad, dtype=np.float64)
        self.dir_pitch = np.asarray(dir_pitch_rad, dtype=np.float64)
        self.params = params
        # the contribution cache holds the ReconState and the search parameters: ``recon`` and
        # ``sp`` below are its (a caller that swaps either swaps them for the cache too)
        self.gains = ContributionCache(self.cands, recon, self.dir_yaw, params)
        self.ahead = GainsAhead(self.gains)
        self.d_ext = float(d_ext_m)
        self.r_neib = float(r_neib_m)
        self.c_ref = float(c_ref) if c_ref > 0 else 1.0
        self.safety = SafetyChecker(clearance_fn, clearance_error_m, params)
        # candidates too close to the d_clear limit are never targets: a vehicle stopped there
        # could not leave by any segment whose guaranteed clearance bound holds
        cc = np.asarray(clearance_fn(self.cands)) - float(clearance_error_m)
        self.usable = cc >= params.safety.d_clear_m + TARGET_CLEARANCE_MARGIN_M
        self.roof: RoofViews | None = None  # extra neighbours at roof view heights (prep)
        self.attract: ViewAttractors | None = None  # extra neighbours at selected views (prep)

    @property
    def recon(self) -> ContributionSource:
        return self.gains.recon

    @recon.setter
    def recon(self, recon: ContributionSource) -> None:
        self.gains.recon = recon

    @property
    def sp(self) -> SearchParams:
        return self.gains.sp

    @sp.setter
    def sp(self, sp: SearchParams) -> None:
        self.gains.sp = sp

    def close(self) -> None:
        """End the search's worker thread (``GainsAhead.close``): called by the owner of the
        PathSearch when its planning call ends, also on an error. A later ``search`` starts a
        new one."""
        self.ahead.close()

    def __enter__(self) -> PathSearch:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def invalidate(self) -> None:
        """Call after committing viewpoints to the ReconState (ContributionCache.invalidate)."""
        self.gains.invalidate()

    def _rest_energy(self, pos: FloatArray, vel: FloatArray, target: FloatArray) -> FloatArray:
        """Time-normalised energy of legs from (pos, vel, a=0) to target at rest: (k,)."""
        lim = self.params.limits
        d = row_norms(target - pos)
        speed = self.sp.cruise_fraction * lim.v_xy_mps
        T = np.maximum(1.5 * d / speed, 1.0)
        z = np.zeros_like(pos)
        co = quintic_coeffs(pos, vel, z, target, z, z, T)
        return geometric_energy(co, T)

    def search(self, start: StartState, task_xy: FloatArray, others: list[Timeline],
               keepouts: list[Keepout], d_end_m: float | None = None,
               deadline: float | None = None, task_z_m: float | None = None,
               task_z_tol_m: float = math.inf) -> SearchResult:
        """Extend from ``start`` towards ``task_xy`` (2,). See the module docstring.
        task_z_m: the task's height (a layered task of a tall scene, planner.recon.tasks3d): v_ext
        climbs towards it, W1's goal is at it, and the task counts reached only within
        task_z_tol_m of it vertically; None: the paper's horizontal task."""
        try:
            return self._search(start, task_xy, others, keepouts, d_end_m, deadline, task_z_m,
                                task_z_tol_m)
        finally:
            self.ahead.drain()  # nothing left reading the state (planner.search.gain_ahead)

    def _search(self, start: StartState, task_xy: FloatArray, others: list[Timeline],
                keepouts: list[Keepout], d_end_m: float | None, deadline: float | None,
                task_z_m: float | None, task_z_tol_m: float) -> SearchResult:
        sp = self.sp
        d_end = sp.d_end_m if d_end_m is None else d_end_m
        task_xy = np.asarray(task_xy, dtype=np.float64)[:2]
        tz = None if task_z_m is None else float(task_z_m)

        def task_dist(p: FloatArray) -> float:
            dh = _norm(p[:2] - task_xy)
            return dh if tz is None else math.hypot(dh, float(p[2]) - tz)
        nodes = _Nodes()
        root = nodes.add(pos=np.asarray(start.pos, float), vel=np.asarray(start.vel, float),
                         t_end=float(start.t_s), parent=-1, cand=-1, views=0, sum_c=0.0,
                         energy=0.0, yaw=start.yaw_rad, pitch=None, c=0.0, coeffs=None, T=0.0)
        p0 = nodes.pos[root][None, :]
        j_norm = 720.0 * (sp.w1_norm_factor * d_end) ** 2
        j_hop = 720.0 * self.d_ext**2
        d_start = task_dist(p0[0])
        best_score: dict[int, float] = {}
        closed: set[int] = set()
        heap: list[tuple[float, int]] = [(0.0, root)]
        expansions = 0
        while heap:
            if expansions >= sp.max_expansions or (deadline is not None
                                                    and time.monotonic() > deadline):
                break
            _, nid = heapq.heappop(heap)
            cand = nodes.cand[nid]
            if cand >= 0:
                if cand in closed:
                    continue
                closed.add(cand)
            pos = nodes.pos[nid]
            if (nodes.views[nid] >= sp.min_views_per_task
                    and _norm(pos[:2] - task_xy) <= d_end
                    and (tz is None or abs(float(pos[2]) - tz) <= task_z_tol_m)):
                return SearchResult(self._backtrack(nodes, nid), True, expansions, "reached")
            expansions += 1
            self._expand(nodes, nid, task_xy, others, keepouts, closed, best_score, heap, j_norm,
                         j_hop, tz)
        # Budget exhausted or open set empty: keep the best partial path, if it made progress.
        dist = [task_dist(p) for p in nodes.pos]
        best = int(np.argmin(dist))
        why = "budget exhausted" if heap else "no safe extension"
        if best != root and dist[best] <= d_start - self.d_ext:
            return SearchResult(self._backtrack(nodes, best), False, expansions,
                                f"{why}; kept the path ending {dist[best]:.0f} m from the task")
        return SearchResult([], False, expansions, why)

    def _neighbours(self, tree: cKDTree, centre: FloatArray, closed: set[int],
                    current: int) -> IntArray:
        """At most neighbours_k usable, not closed candidates within r_neib of centre (in the
        tree's metric); none: the radius grows x1.5, up to 3 times."""
        radius = self.r_neib
        for _ in range(4):
            _, ii = tree.query(centre, k=self.sp.neighbours_k, distance_upper_bound=radius)
            ii = np.atleast_1d(ii)
            ii = ii[ii < len(self.cands)]
            ii = np.array([i for i in ii if self.usable[i] and i not in closed and i != current],
                          dtype=np.int64)
            if len(ii):
                return ii
            radius *= 1.5
        return np.zeros(0, dtype=np.int64)

    def _safe_moves(self, pos: FloatArray, vel: FloatArray, targets: FloatArray, t0_s: float,
                    others: list[Timeline], keepouts: list[Keepout], aim: FloatArray
                    ) -> tuple[FloatArray, FloatArray, FloatArray, IntArray, IntArray]:
        """The hops from (pos, vel) to the targets (planner.search.hops: at cruise velocity,
        and with hop_model "turn" also slower), and the indices of those within the limits,
        safe, and from whose end the vehicle can brake safely. -> coeffs, T, v1 (one row per
        hop), sel, and rows: each hop's index in targets. aim: the task (3,)."""
        hops = hop_moves(pos, vel, targets, aim, self.params.limits, self.sp)
        coeffs, T, v1, ok, rows = hops.coeffs, hops.T_s, hops.v1, hops.ok, hops.rows
        targets = targets[rows]
        sel = np.flatnonzero(ok)
        if len(sel):
            safe, _, _ = self.safety.check(coeffs[sel], T[sel], t0_s, others, keepouts)
            sel = sel[safe]
        if len(sel):
            # every node must be able to stop safely (so no search ends in a dead end)
            sc, sT = stop_segments(targets[sel], v1[sel], self.params.limits)
            stop_ok, _, _ = self.safety.check(sc, sT, t0_s + T[sel], others, keepouts)
            sel = sel[stop_ok]
        return coeffs, T, v1, sel, rows

    def _expand(self, nodes: _Nodes, nid: int, task_xy: FloatArray, others: list[Timeline],
                keepouts: list[Keepout], closed: set[int], best_score: dict[int, float],
                heap: list[tuple[float, int]], j_norm: float, j_hop: float,
                task_z: float | None = None) -> None:
        sp = self.sp
        pos, vel = nodes.pos[nid], nodes.vel[nid]
        # v_ext at the node's height with level_tangent (see SearchParams.level_tangent)
        heading = np.array([vel[0], vel[1], 0.0]) if sp.level_tangent else vel
        speed = _norm(heading)
        to_task = np.array([task_xy[0] - pos[0], task_xy[1] - pos[1], 0.0])
        d_task = _norm(to_task)
        # a layered task (tall scene): v_ext climbs (or descends) towards the task's height,
        # at most as much as it goes ahead; the transit leg aims at the task in 3D
        dz_task = 0.0 if task_z is None else task_z - float(pos[2])
        to_task3 = np.array([to_task[0], to_task[1], dz_task])
        d_task3 = _norm(to_task3)
        if speed > 0.2:
            tangent = heading / speed
        else:
            tangent = to_task / d_task if d_task > 1e-6 else np.array([1.0, 0.0, 0.0])
        # the stretched metric first; if none of its neighbours is safe, the plain Euclidean
        # ball (the paper's), so a vehicle can still climb over what blocks its level; then the
        # ball half as far ahead (an obstacle between v_curr and v_ext)
        tries = [(tree, zs, self.d_ext) for tree, zs in self._trees]
        tries.append((self.tree, np.ones(3), 0.5 * self.d_ext))
        transit_tried = False
        for tree, zs, ahead in tries:
            v_ext = pos + ahead * tangent
            v_ext[2] += float(np.clip(dz_task, -ahead, ahead))
            idx = self._neighbours(tree, v_ext * zs, closed, nodes.cand[nid])
            if self.roof is not None and len(idx):
                more = self.roof.extra(v_ext, self.usable, closed, nodes.cand[nid])
                idx = np.array(list(dict.fromkeys([*idx.tolist(), *more.tolist()])), np.int64)
            if self.attract is not None and len(idx):
                more = self.attract.extra(v_ext, self.usable, closed, nodes.cand[nid],
                                          self.recon)  # type: ignore[arg-type]
                idx = np.array(list(dict.fromkeys([*idx.tolist(), *more.tolist()])), np.int64)
            transit = len(idx) == 0
            if transit:
                if d_task3 < 1e-6:
                    self.ahead.collect()
                    return
                if transit_tried:  # the direct leg does not depend on the try: unsafe again
                    continue
                transit_tried = True
                targets = (pos + to_task3 / d_task3 * min(d_task3, 2 * self.d_ext))[None, :]
            else:
                targets = self.cands[idx]
                if sp.gain_when == "ahead":
                    self.ahead.submit(idx)  # their contributions beside the check (gain_ahead)
            coeffs, T, v1, sel, rows = self._safe_moves(pos, vel, targets, nodes.t_end[nid],
                                                        others, keepouts, pos + to_task3)
            if len(sel):
                break
            if not transit:
                log.debug("all %d neighbours unsafe at node %d", len(targets), nid)
        self.ahead.collect()
        if len(sel) == 0:
            return
        targets = targets[rows]  # one row per hop (planner.search.hops)
        if not transit:
            idx = idx[rows]
        e_seg = geometric_energy(coeffs[sel], T[sel])
        e_neib = nodes.energy[nid] + e_seg
        goal_z = targets[sel, 2] if task_z is None else np.full(len(sel), task_z)
        goal = np.column_stack([np.repeat(task_xy[None, :], len(sel), axis=0), goal_z])
        e_pre = e_neib + self._rest_energy(targets[sel], v1[sel], goal)
        w1 = np.exp(np.clip(sp.b1 * e_pre / j_norm, -600.0, 600.0))
        if not transit:
            # a target's slower hops (planner.search.hops) share its ray casts: each once
            safe = np.array(list(dict.fromkeys(idx[sel].tolist())), np.int64)
            if sp.gain_when == "after_check" and self.ahead.on:
                self.ahead.submit(safe)  # computed in two threads (gain_ahead), then cached
                self.ahead.collect()
            else:
                self.gains.prefetch(safe)
        attract = self.attract if sp.view_attractor_bonus > 0 and not transit else None
        for r, s in enumerate(sel):
            cand = -1 if transit else int(idx[s])
            if transit:
                di, cv, yaw, pitch = -1, 0.0, nodes.yaw[nid], None
            else:
                di, raw = self.gains.best_direction(cand, nodes.yaw[nid], float(T[s]))
                cv = raw / self.c_ref
                yaw, pitch = float(self.dir_yaw[di]), float(self.dir_pitch[di])
            views = nodes.views[nid] + (0 if transit else 1)
            sum_c = nodes.sum_c[nid] + cv + (
                sp.view_attractor_bonus if attract is not None and attract.is_open(cand) else 0.0)
            w2 = sum_c / views if views else 0.0
            w3 = sum_c / (1.0 + float(e_neib[r]) / j_hop)
            score = float(w1[r]) - sp.b2 * w2 - sp.b3 * w3
            if cand >= 0 and score >= best_score.get(cand, math.inf):
                continue
            child = nodes.add(pos=targets[s].copy(), vel=v1[s].copy(),
                              t_end=nodes.t_end[nid] + float(T[s]), parent=nid, cand=cand,
                              views=views, sum_c=sum_c, energy=float(e_neib[r]), yaw=yaw,
                              pitch=pitch, c=cv, coeffs=coeffs[s].copy(), T=float(T[s]))
            if cand >= 0:
                best_score[cand] = score
            heapq.heappush(heap, (score, child))

    @staticmethod
    def _backtrack(nodes: _Nodes, nid: int) -> list[Step]:
        steps: list[Step] = []
        while nodes.parent[nid] >= 0:
            co = nodes.coeffs[nid]
            assert co is not None
            steps.append(Step(coeffs=co, T_s=nodes.T[nid], end_pos=nodes.pos[nid],
                              end_vel=nodes.vel[nid], cand=nodes.cand[nid], yaw_rad=nodes.yaw[nid],
                              pitch_rad=nodes.pitch[nid], c=nodes.c[nid]))
            nid = nodes.parent[nid]
        steps.reverse()
        return steps
