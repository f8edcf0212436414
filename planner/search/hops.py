"""The search's hop model: the quintic segments (hops) a node of the hybrid-A* search
(planner.search.hybrid_astar) can be extended by, and the end velocity each of them has.

The paper (Sui et al. 2023, 3.3.2-3.3.3) grows the trajectory by "a smooth trajectory segment"
to each neighbour and scores it by its jerk energy (eq. 13-14); it does not say what velocity a
segment ends with. Two models (``SearchParams.hop_model``):

- ``"cruise"`` (the former model, kept as an option): every hop ends with velocity along its
  chord at ``cruise_fraction`` of the speed limit, a = 0. A hop that turns by more than about
  15 deg at cruise breaks the acceleration limit at its nominal time, so ``fit_segments``
  stretches it, and with its boundary velocities fixed a stretched quintic flies a wide S
  (its time-normalised jerk energy grows a thousandfold: docs/benchmarks.md, h-group9). A task
  behind the vehicle is then reached by a wide arc: on demo a task 32 m behind took 211 m.
- ``"turn"`` (default; our choice): a hop may also end slower, at each fraction of
  ``turn_speed_levels`` of the cruise velocity along the chord (default 0.5: half the cruise
  speed). Every variant is scored as the paper scores (W1 on the jerk energy of the path so far
  plus the predicted rest leg, W2 / W3 on the contributions): a slow end costs the jerk of
  braking, and a straight pass at cruise costs almost nothing, so straight runs stay at cruise
  and the slow ends win where they make the way on cheaper (a turn, a task behind). The same
  task 32 m behind: 112 m, 39 s of flight (tests/test_search_hops.py).

Which targets get the slow variants (``turn_offer_deg``, default 90): those whose cruise hop had
to be stretched beyond its nominal time (a turn the cruise hop cannot make), and those whose task
direction, seen from the target, is more than ``turn_offer_deg`` off the chord (the task is
behind: the next hop must turn back). The others keep the cruise hop only. None: every target
gets every level.

A level 0 (to rest; then the search's tangent at rest points at the task, a brake-turn-go) is
possible but not the default: on demo and castle (0.5, 0) planned the shortest missions of all
(0.63 / 0.52x TSP's), but on town 19 % of the hops ended at rest, each search reached its task
in 3.8 hops with few views on the way, and the plan stopped on max_rounds (60) at 91.7 % in 2260
s against cruise's 1423 s (docs/benchmarks.md, h-turn10).

Every hop is a quintic from the node's state (position, velocity, acceleration 0) to the target
with a = 0 at its end, fitted within the limits by ``fit_segments`` (compiled:
``planner.search.compiled_fit.fit_segments_jit``, the same bits): continuity (C2) and the
limits hold by construction, whichever end speed it has.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.arrays import BoolArray, FloatArray, IntArray, row_norms
from planner.params import SearchParams, VehicleLimits
from planner.search.compiled_fit import fit_segments_jit
from planner.search.kernels import cruise_velocity, nominal_time

__all__ = ["HOP_MODELS", "Hops", "hop_moves"]

#: the values of ``SearchParams.hop_model``
HOP_MODELS = ("cruise", "turn")


@dataclass(frozen=True)
class Hops:
    """Hops from one node: n segments (n >= the k targets given).

    rows: (n,) index of each hop's target in the targets given; v1: (n, 3) end velocity m/s
    ENU; coeffs: (n, 3, 6) (planner.search.kernels layout); T_s: (n,); ok: (n,) within the
    limits. The cruise hop of target i is row i (rows[:k] = 0..k-1); slow variants follow."""

    rows: IntArray
    v1: FloatArray
    coeffs: FloatArray
    T_s: FloatArray
    ok: BoolArray


def _turning(pos: FloatArray, targets: FloatArray, aim: FloatArray, T_s: FloatArray,
             T_nominal_s: FloatArray, offer_deg: float | None) -> BoolArray:
    """(k,) bool: the targets that get slow variants (see the module docstring)."""
    if offer_deg is None:
        return np.ones(len(targets), dtype=np.bool_)
    stretched = T_s > T_nominal_s * (1.0 + 1e-9)
    chord = targets[:, :2] - pos[None, :2]
    onward = aim[None, :2] - targets[:, :2]
    norms = row_norms(chord) * row_norms(onward)
    cos = np.einsum("ij,ij->i", chord, onward) / np.maximum(norms, 1e-12)
    off = (norms > 1e-12) & (cos < math.cos(math.radians(offer_deg)))
    return np.asarray(stretched | off)


def hop_moves(pos: FloatArray, vel: FloatArray, targets: FloatArray, aim: FloatArray,
              limits: VehicleLimits, sp: SearchParams) -> Hops:
    """The hops from (pos (3,), vel (3,), a = 0) to each of targets (k, 3) under
    ``sp.hop_model``; aim (3,): where the search heads (the task), for ``turn_offer_deg``."""
    k = len(targets)
    p0 = np.repeat(pos[None, :], k, axis=0)
    v0 = np.repeat(vel[None, :], k, axis=0)
    a0 = np.zeros_like(p0)
    v1 = cruise_velocity(targets - p0, limits, sp.cruise_fraction)
    coeffs, T, ok = fit_segments_jit(p0, v0, a0, targets, v1, limits, sp.cruise_fraction)
    rows = np.arange(k, dtype=np.int64)
    levels = sp.turn_speed_levels if sp.hop_model == "turn" else ()
    if not levels or k == 0:
        return Hops(rows, v1, coeffs, T, ok)
    T_nom = nominal_time(p0, targets, limits, sp.cruise_fraction)
    turn = np.flatnonzero(_turning(pos, targets, aim, T, T_nom, sp.turn_offer_deg))
    if turn.size == 0:
        return Hops(rows, v1, coeffs, T, ok)
    m = turn.size
    rep = np.tile(turn, len(levels))  # level-major
    scale = np.repeat(np.asarray(levels, dtype=np.float64), m)[:, None]
    v1s = v1[rep] * scale
    cs, Ts, oks = fit_segments_jit(p0[rep], v0[rep], a0[rep], targets[rep], v1s, limits,
                                   sp.cruise_fraction)
    return Hops(np.concatenate([rows, rep]), np.concatenate([v1, v1s]),
                np.concatenate([coeffs, cs]), np.concatenate([T, Ts]),
                np.concatenate([ok, oks]))
