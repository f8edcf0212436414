"""How the TSP baseline flies from view to view (planner.baselines.tsp): straight where that is
clear, else along a roadmap of the candidate viewpoints, and out of the other vehicles' launch
columns.

``Roadmap`` joins candidates closer than 1.8 lattice steps whose edge, probed along its length
(``EDGE_PROBES``, at most ``EDGE_PROBE_SPACING_M`` apart), keeps d_clear with the search's target
margin (``TARGET_CLEARANCE_MARGIN_M``). ``Roadmap.connect`` turns a vehicle's piece of the tour
into legs: from its start point to each view in turn and back. A leg is the straight line when
that keeps d_clear + 0.5 m from the mesh and the baseline's separation (``paper.baseline_
separation_m``) from every other vehicle's launch column (``Keepout.launch_column``, the
planner's rule: the vehicle on the ground or hovering at its start point before it leaves and
after it is back), else the shortest path on the roadmap without the edges and nodes that come
closer to one of those columns (a graph per set of columns, built once), flown through its
waypoints without stopping where that smooth curve keeps d_clear and the columns' separation,
else rest to rest along the checked edges.

Columns: what a crew flying these pieces from a shared launch strip keeps out of, as the
planner's search does (planner.mission.outer_loop). Before (to 2026-12-25) the legs ignored
them: 8 of the 18 TSP plans of demo and statue (3 vehicles, bench_baseline_validity's nine
targets) failed the validity check, 7 with a leg 0.71-4.23 m from another vehicle's column and
one with two vehicles 4.90 m apart; since, all of them and those of castle, town, school and
tower pass (docs/benchmarks.md, "Baselines flown validly at every target").
"""

from __future__ import annotations

import logging
import math
from typing import Any

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from planner.arrays import BoolArray, FloatArray
from planner.baselines.paper import Leg
from planner.params import PlannerParams
from planner.search.hybrid_astar import TARGET_CLEARANCE_MARGIN_M
from planner.search.kernels import Keepout, column_distance
from planner.traj.trajectory import min_jerk_through

log = logging.getLogger(__name__)

# points checked along each roadmap edge (evenly spaced, ends included): at least this many, and
# at most EDGE_PROBE_SPACING_M apart
EDGE_PROBES = 5
# the roadmap's probes are at most this far apart and must clear d_clear by the search's target
# margin (TARGET_CLEARANCE_MARGIN_M): the clearance field is 1-Lipschitz, so the whole edge keeps
# d_clear + margin - spacing / 2 on the field, above what the validity check's bound along a
# trajectory needs. Before (5 probes at d_clear), a castle edge probed at 3.10 m had 3.08 m
# between its probes and the check's bound along it (2.98 m) failed the TSP plan, with the mesh
# 5.1 m away (2026-12-24; 51 of 204,582 castle edges dropped, the roadmap still connected).
# The distance to a launch column is 1-Lipschitz too: probes keep the separation + spacing / 2.
EDGE_PROBE_SPACING_M = 0.5
# a straight leg is checked at points this far apart; it keeps d_clear + this margin
LINE_STEP_M = 0.5
LINE_CLEAR_MARGIN_M = 0.5
# nearest roadmap nodes tried as a leg's entry / exit node (the first outside the columns)
ENTRY_NODES = 16


class Roadmap:
    """The candidates' roadmap and the legs between views (see the module docstring)."""

    def __init__(self, cands: FloatArray, space: Any, params: PlannerParams, step_m: float,
                 sep_m: float) -> None:
        self.cands, self.space, self.params, self.sep_m = cands, space, params, sep_m
        self.tree = cKDTree(cands)
        pairs = self.tree.query_pairs(1.8 * step_m, output_type="ndarray")
        # every edge checked along its length (flown rest to rest it is a straight line)
        self.n_probes = max(EDGE_PROBES, math.ceil(1.8 * step_m / EDGE_PROBE_SPACING_M) + 1)
        clr = np.asarray(space.clearance_m(self._probes(pairs).reshape(-1, 3))).reshape(
            self.n_probes, -1)
        ok = clr.min(axis=0) - float(space.error_bound_m) >= (params.safety.d_clear_m
                                                              + TARGET_CLEARANCE_MARGIN_M)
        self.pairs = pairs[ok]
        self.w = np.linalg.norm(cands[self.pairs[:, 0]] - cands[self.pairs[:, 1]], axis=1)
        self._graphs: dict[tuple[tuple[float, ...], ...], tuple[Any, BoolArray]] = {}

    def _probes(self, pairs: Any) -> FloatArray:
        f = np.linspace(0.0, 1.0, self.n_probes)[:, None, None]
        return np.asarray(self.cands[pairs[:, 0]][None] * (1.0 - f)
                          + self.cands[pairs[:, 1]][None] * f)

    def _graph(self, keepouts: list[Keepout]) -> tuple[Any, BoolArray]:
        """(csr graph, (m,) bool nodes outside the columns) without the edges and nodes closer
        than sep_m (+ half the probe spacing) to one of ``keepouts``; built once per set."""
        key = tuple((*(float(v) for v in k.xy), k.z_low_m, k.z_high_m) for k in keepouts)
        if key not in self._graphs:
            need = self.sep_m + EDGE_PROBE_SPACING_M / 2
            node_ok = column_distance(self.cands, keepouts) >= need
            pairs, w = self.pairs, self.w
            if keepouts:
                d = column_distance(self._probes(pairs).reshape(-1, 3), keepouts)
                keep = d.reshape(self.n_probes, -1).min(axis=0) >= need
                pairs, w = pairs[keep], w[keep]
            m = len(self.cands)
            g = coo_matrix((np.concatenate([w, w]), (np.concatenate([pairs[:, 0], pairs[:, 1]]),
                                                     np.concatenate([pairs[:, 1], pairs[:, 0]]))),
                           shape=(m, m)).tocsr()
            self._graphs[key] = (g, node_ok)
        return self._graphs[key]

    def _line_ok(self, a: FloatArray, b: FloatArray, keepouts: list[Keepout]) -> bool:
        s = np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / LINE_STEP_M) + 1))[:, None]
        line = a + s * (b - a)
        sf = self.params.safety
        if (np.asarray(self.space.clearance_m(line)) - float(self.space.error_bound_m)).min() \
                < sf.d_clear_m + LINE_CLEAR_MARGIN_M:
            return False
        return bool(column_distance(line, keepouts).min() >= self.sep_m + LINE_STEP_M / 2)

    def _entry(self, p: FloatArray, node_ok: BoolArray) -> int:
        """The nearest roadmap node to p outside the columns (the nearest one if none is)."""
        _, idx = self.tree.query(p, k=min(ENTRY_NODES, len(self.cands)))
        idx = np.atleast_1d(idx)
        good = [int(i) for i in idx if node_ok[int(i)]]
        return good[0] if good else int(idx[0])

    def route(self, a: FloatArray, b: FloatArray, keepouts: list[Keepout]) -> FloatArray:
        """Waypoints (k >= 2, 3) from a to b: the straight line when it is clear, else the
        shortest roadmap path between the nodes nearest to a and b (outside the columns)."""
        if self._line_ok(a, b, keepouts):
            return np.array([a, b])
        graph, node_ok = self._graph(keepouts)
        ia, ib = self._entry(a, node_ok), self._entry(b, node_ok)
        _, pred = dijkstra(graph, indices=ia, return_predecessors=True)
        path = [ib]
        while path[-1] != ia and pred[path[-1]] >= 0:
            path.append(int(pred[path[-1]]))
        if path[-1] != ia:
            log.warning("tsp baseline: no roadmap path between two views outside the launch "
                        "columns; the leg is flown straight (the validity check reports it)")
            return np.array([a, b])
        mid = self.cands[path[::-1]]
        # the nearest nodes are kept unless they are a and b themselves (the start point is no
        # candidate: a line from it to the second node was never checked)
        inner = [q for q in mid if np.linalg.norm(q - a) > 1e-9 and np.linalg.norm(q - b) > 1e-9]
        return np.vstack([a, *inner, b]) if inner else np.array([a, b])

    def _flown_ok(self, pts: FloatArray, keepouts: list[Keepout]) -> bool:
        """The smooth curve through pts (as ``paper._fly`` flies a leg) keeps d_clear from the
        mesh and sep_m from the columns (guaranteed lower bounds, both fields 1-Lipschitz)."""
        from planner.mission.separation import min_clearance

        tr = min_jerk_through(pts, None, None, None, (0, 0, 0), (0, 0, 0), self.params.limits)
        d, _ = min_clearance(tr, self.space.clearance_m, float(self.space.error_bound_m))
        if d < self.params.safety.d_clear_m:
            return False
        if not keepouts:
            return True
        dc, _ = min_clearance(tr, lambda p: column_distance(np.asarray(p), keepouts), 0.0)
        return bool(dc >= self.sep_m)

    def legs_along(self, pts: FloatArray, yaw_rad: float, pitch_rad: float, at: list[float],
                   keepouts: list[Keepout]) -> list[Leg]:
        """One leg through pts, or rest to rest along the checked edges where its curve would
        not keep clear (the last one carries the photo)."""
        if len(pts) <= 2 or self._flown_ok(pts, keepouts):
            return [Leg(pts, yaw_rad, pitch_rad, at)]
        n = len(pts) - 1
        return [Leg(pts[k:k + 2], yaw_rad, pitch_rad, at if k == n - 1 else [])
                for k in range(n)]

    def connect(self, start: FloatArray, piece: list[Leg], keepouts: list[Keepout]
                ) -> list[Leg]:
        """A vehicle's legs: from its start point to each view of its piece (a photo at each)
        and back, out of ``keepouts`` (the other vehicles' launch columns)."""
        out, cur, cur_yaw = [], start, piece[0].yaw if piece else 0.0
        for lg in piece:
            out += self.legs_along(self.route(cur, lg.pts[-1], keepouts), lg.yaw, lg.pitch,
                                   [1.0], keepouts)
            cur, cur_yaw = lg.pts[-1], lg.yaw
        out += self.legs_along(self.route(cur, start, keepouts), cur_yaw, 0.0, [], keepouts)
        return out


__all__ = ["EDGE_PROBES", "EDGE_PROBE_SPACING_M", "Roadmap"]
