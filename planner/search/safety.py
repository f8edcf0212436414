"""The path search's batch safety test of candidate segments (clearance, planned separation,
keep-out columns): ``SafetyChecker`` (moved here from planner.search.kernels, whose layout it
takes: coeffs (k, 3, 6) power basis in local time, T (k,) seconds).

The test samples each segment at n evenly spaced times and bounds what lies between two
consecutive samples i, i + 1 by how far the vehicle can move between them, s = v dt (v a bound
on its speed): a point of the curve a metres (along the curve) from sample i and b from sample
i + 1, a + b <= s, keeps a clearance of at least max(c_i - a, c_{i+1} - b) >=
(c_i + c_{i+1} - s) / 2 (a clearance changes at most as fast as the vehicle moves), and a
distance to another vehicle (which moves at most v_max) of at least
(d_i + d_{i+1} - (v + v_max) dt) / 2. A segment is safe when the smallest of these bounds keeps
d_clear + 0.15 m (clearance minus the field's error bound) and the planned separation + 0.05 m.

**Fine test** (always): n such that samples lie ``sample_spacing_m`` (0.5 m) apart at v = v_max,
the vehicle's largest speed within its limits (at least 8 samples, at most 400).

**Coarse first** (``SearchParams.safe_check_coarse_spacing_m``; None: off, the fine test only):
every segment is first tested with samples that far apart at its *own* speed bound v (the
largest norm of its velocity's Bernstein control points, ``planner.search.boxes.speed_bounds``:
the velocity lies in their convex hull, so its norm never exceeds theirs), by the same bounds,
and accepted only if its bounds keep the thresholds **plus** what the fine test can lose
against them: every point of the curve, the fine samples included, keeps at least the coarse
clearance bound B (1-Lipschitz), so the fine bound min (c_j + c_{j+1} - s_f) / 2 is at least
B - s_f / 2 (s_f = v_max dt_f, the fine step), and likewise the fine separation bound is at
least the coarse one minus s_f (relative speed 2 v_max). So a segment the coarse test accepts
is one the fine test accepts, and the others get the fine test itself (with the sample count
of the whole batch, as before): the decisions are the fine test's wherever the field is
1-Lipschitz along the curve (tested; on castle's 3107 checks of a plan, all equal). The final
validity check of a plan (planner.mission.separation, planner.yardstick.evaluate.check_plan)
does not use this test.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import BoolArray, FloatArray
from planner.params import PlannerParams
from planner.search.boxes import speed_bounds
from planner.search.compiled_safety import (
    PackedTimelines,
    keepout_rows,
    sample_points,
    sampled_bounds,
)
from planner.search.kernels import (
    ClearanceFn,
    Keepout,
    Timeline,
    evaluate,
    min_distance_to_others,
)

#: the fewest samples of a segment in the fine test (the former test's value, kept)
FINE_MIN_SAMPLES = 8
#: the fewest samples in the coarse test (its two ends and the middle)
COARSE_MIN_SAMPLES = 3
#: the most samples of a segment in either test
MAX_SAMPLES = 400
#: the clearance bound must exceed d_clear by this (the final check bounds clearance within 0.1 m)
CLEARANCE_SLACK_M = 0.15
#: the separation bound must exceed the planned separation by this (float rounding)
SEPARATION_SLACK_M = 0.05


_UNIT_TIMES: dict[int, FloatArray] = {}


def _unit_times(n: int) -> FloatArray:
    """``np.linspace(0, 1, n)``, computed once per n (read-only)."""
    u = _UNIT_TIMES.get(n)
    if u is None:
        u = np.linspace(0.0, 1.0, n)
        u.flags.writeable = False
        _UNIT_TIMES[n] = u
    return u


class SafetyChecker:
    """Batch safety test of candidate segments (clearance, separation, keep-out columns). See
    the module docstring; ``coarse_spacing_m`` comes from
    ``SearchParams.safe_check_coarse_spacing_m`` unless given."""

    def __init__(self, clearance_fn: ClearanceFn, clearance_error_m: float,
                 params: PlannerParams, sample_spacing_m: float = 0.5,
                 coarse_spacing_m: float | None = None, compiled: bool = True) -> None:
        self.clearance_fn = clearance_fn
        self.err = float(clearance_error_m)
        self.d_clear = params.safety.d_clear_m
        # planned separation: d_safe + margin (params.SafetyParams.planned_separation_m)
        self.d_safe = params.safety.planned_separation_m
        self.v_max = params.limits.v_max_mps
        self.spacing = sample_spacing_m
        self.coarse_spacing_m = (params.search.safe_check_coarse_spacing_m
                                 if coarse_spacing_m is None else coarse_spacing_m)
        # extra distance beyond the test's own bound before a vehicle counts as far (float
        # rounding of the box and of the samples)
        self.box_margin_m = 0.5
        # the sampled test compiled (planner.search.compiled_safety: the same bits); False: the
        # numpy test, its reference twin
        self.compiled = compiled
        self._packed: PackedTimelines | None = None

    def _near_others(self, pts: FloatArray, t0_s: FloatArray, T_s: FloatArray, step_m: float,
                     others: list[Timeline]) -> tuple[list[Timeline], float]:
        """The timelines that may come within the test's reach of the sampled points pts
        (k, m, 3) during [min t0, max t0 + T], and the smallest box distance (metres) of the
        others (inf if none): their sampled separation would pass the test for every row."""
        if not others:
            return others, math.inf
        plo, phi = pts.reshape(-1, 3).min(axis=0), pts.reshape(-1, 3).max(axis=0)
        t_lo, t_hi = float(t0_s.min()), float((t0_s + T_s).max())
        need = self.d_safe + 0.05 + step_m + self.box_margin_m
        near: list[Timeline] = []
        far = math.inf
        for tl in others:
            box = tl.box_between(t_lo, t_hi)
            if box is None:
                continue
            gap = np.maximum(0.0, np.maximum(box[0] - phi, plo - box[1]))
            g = float(np.sqrt(gap @ gap))
            if g >= need:
                far = min(far, g)
            else:
                near.append(tl)
        return near, far

    def check(self, coeffs: FloatArray, T_s: FloatArray, t0_s: float | FloatArray,
              others: list[Timeline], keepouts: list[Keepout]
              ) -> tuple[BoolArray, FloatArray, FloatArray]:
        """coeffs (k, 3, 6), T (k,) starting at mission time(s) t0 (scalar or (k,)) ->
        (ok, clearance, separation) per segment: the lower bounds of the test that decided
        (both tests' bounds are valid; a segment given both keeps the larger)."""
        T = np.asarray(T_s, dtype=np.float64)
        t0 = (np.full(T.shape, float(t0_s)) if np.ndim(t0_s) == 0
              else np.broadcast_to(np.asarray(t0_s, dtype=np.float64), T.shape))
        if len(T) == 0:  # nothing to test (the sampled test needs a segment)
            return np.zeros(0, dtype=np.bool_), np.zeros(0), np.zeros(0)
        n_fine = self._fine_samples(T)
        if self.coarse_spacing_m is None:
            return self._test(coeffs, T, t0, others, keepouts, n_fine, None)
        vb = speed_bounds(coeffs, T)
        n = int(min(MAX_SAMPLES, max(COARSE_MIN_SAMPLES, math.ceil(
            float((vb * T).max()) / self.coarse_spacing_m) + 1)))
        _, clr, sep = self._test(coeffs, T, t0, others, keepouts, n, vb)
        # accepted only where the fine test provably accepts too (module docstring)
        step_f = self.v_max * T / (n_fine - 1)
        ok = ((clr >= self.d_clear + CLEARANCE_SLACK_M + step_f / 2)
              & (sep >= self.d_safe + SEPARATION_SLACK_M + step_f))
        bad = np.flatnonzero(~ok)
        if bad.size:
            ok_f, clr_f, sep_f = self._test(coeffs[bad], T[bad], t0[bad], others, keepouts,
                                            n_fine, None)
            ok[bad] = ok_f
            clr[bad] = np.maximum(clr[bad], clr_f)
            sep[bad] = np.maximum(sep[bad], sep_f)
        return ok, clr, sep

    def _fine_samples(self, T: FloatArray) -> int:
        """The fine test's number of samples for a batch of segment times T (k,)."""
        if len(T) == 0:
            return FINE_MIN_SAMPLES
        return int(min(MAX_SAMPLES, max(FINE_MIN_SAMPLES, math.ceil(
            self.v_max * float(T.max()) / self.spacing) + 1)))

    def _test(self, coeffs: FloatArray, T: FloatArray, t0: FloatArray, others: list[Timeline],
              keepouts: list[Keepout], n: int, speed_mps: FloatArray | None
              ) -> tuple[BoolArray, FloatArray, FloatArray]:
        """One sampled test (module docstring) with n samples per segment: speed_mps (k,) the
        segments' speed bounds, or None for v_max (the fine test)."""
        if self.compiled:
            return self._test_compiled(coeffs, T, t0, others, keepouts, n, speed_mps)
        if speed_mps is None:
            step = (self.v_max * T / (n - 1))[:, None]  # max travel between samples
            rel = 2 * step  # another vehicle moves at most v_max too
        else:
            step = (speed_mps * T / (n - 1))[:, None]
            rel = ((speed_mps + self.v_max) * T / (n - 1))[:, None]
        u = _unit_times(n)
        tau = u[None, :] * T[:, None]
        pts = evaluate(coeffs, tau, 0)
        c = self.clearance_fn(pts.reshape(-1, 3)).reshape(len(T), n) - self.err
        clr = ((c[:, :-1] + c[:, 1:] - step) / 2).min(axis=1)
        # another vehicle provably farther than the test needs over the segments' time window
        # (bounding boxes, ``Timeline.box_between``) is not sampled: ``ok`` is the same, and its
        # box distance stands in for its sampled one in ``separation`` (a lower bound still)
        near, far_m = self._near_others(pts, t0, T, float(step.max()), others)
        d = min_distance_to_others(pts, t0[:, None] + tau, near, keepouts, per_sample=True)
        sep = ((d[:, :-1] + d[:, 1:] - rel) / 2).min(axis=1)
        sep = np.minimum(sep, far_m - step[:, 0])
        ok = (clr >= self.d_clear + CLEARANCE_SLACK_M) & (sep >= self.d_safe + SEPARATION_SLACK_M)
        return ok, clr, sep

    def _test_compiled(self, coeffs: FloatArray, T: FloatArray, t0: FloatArray,
                       others: list[Timeline], keepouts: list[Keepout], n: int,
                       speed_mps: FloatArray | None
                       ) -> tuple[BoolArray, FloatArray, FloatArray]:
        """``_test`` by the compiled kernels (planner.search.compiled_safety): the same bits."""
        if speed_mps is None:
            step = self.v_max * T / (n - 1)
            rel = 2 * step
        else:
            step = speed_mps * T / (n - 1)
            rel = (speed_mps + self.v_max) * T / (n - 1)
        pts, tau = sample_points(coeffs, T, _unit_times(n))
        c = self.clearance_fn(pts.reshape(-1, 3)).reshape(len(T), n)
        if self._packed is None or not self._packed.holds(others):
            self._packed = PackedTimelines(others)
        return sampled_bounds(pts, c, tau, t0, T, step, rel, self.err,
                              self.d_clear + CLEARANCE_SLACK_M, self.d_safe + SEPARATION_SLACK_M,
                              self.d_safe + 0.05, self.box_margin_m, self._packed,
                              keepout_rows(keepouts))
