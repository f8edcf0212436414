"""The search's sampled safety test (planner.search.safety, ``SafetyChecker._test``) as two
compiled loops (numba) around the clearance look-up, which stays the scene's own
(``planner.scene.space.FreeSpace.clearance_m``, scipy): ``sample_points`` (the segments'
positions at the test's sample times, Horner as ``planner.search.kernels.evaluate``) and
``sampled_bounds`` (the clearance and separation bounds of the module docstring of
planner.search.safety, the screen of far vehicles by their bounding boxes,
``Timeline.box_between``, and the sampled distances to the near ones and to the keep-out columns,
``min_distance_to_others``). A test is then ~4 calls instead of ~60 numpy calls on arrays of a
few hundred numbers.

**The same bits as the numpy twin** (``SafetyChecker(compiled=False)``, which stays the
reference; tests/test_compiled_kernels.py compares the two on random batches, exactly): every
value is formed by the same IEEE operations in the same order as numpy forms it (Horner from the
highest coefficient, starting from 0; norms as ``row_norms``: the squares added in index order,
then sqrt; ``np.hypot`` is C ``hypot`` in both; ``np.clip``, ``np.minimum`` and the reductions
with numpy's handling of NaN). Not fast-math, ``cache=True``, ``nogil=True``
(planner.search.jit).

Timelines are passed packed (``PackedTimelines``: every timeline's segments one after the other,
with offsets, and the Bernstein boxes ``Timeline.box_between`` uses, computed by the same numpy
code), keyed by the identity of the timelines, so a search packs its others once.
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import BoolArray, FloatArray, IntArray
from planner.search.jit import kernel_array, njit
from planner.search.kernels import Keepout, Timeline


@njit
def _np_minimum(a: float, b: float) -> float:
    """``np.minimum`` of two floats (a NaN wins)."""
    return a if (a <= b or a != a) else b


@njit
def _np_maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (a NaN wins)."""
    return a if (a >= b or a != a) else b


@njit
def _py_max(a: float, b: float) -> float:
    """Python's ``max(a, b)`` of two floats (the first of equals; a NaN b is never larger)."""
    return b if b > a else a


@njit
def _clip_index(i: int, lo: int, hi: int) -> int:
    """``min(max(i, lo), hi)`` of ints."""
    return hi if (lo if i < lo else i) > hi else (lo if i < lo else i)


@njit
def _sample_points(coeffs: FloatArray, T: FloatArray, u: FloatArray
                   ) -> tuple[FloatArray, FloatArray]:
    k, n = T.shape[0], u.shape[0]
    tau = np.empty((k, n))
    pts = np.empty((k, n, 3))
    for i in range(k):
        for s in range(n):
            t = u[s] * T[i]
            tau[i, s] = t
            for d in range(3):
                acc = 0.0
                for j in range(5, -1, -1):
                    acc = acc * t + coeffs[i, d, j]
                pts[i, s, d] = acc
    return pts, tau


def sample_points(coeffs: FloatArray, T_s: FloatArray, u: FloatArray
                  ) -> tuple[FloatArray, FloatArray]:
    """coeffs (k, 3, 6), T (k,) s, u (n,) unit times -> positions (k, n, 3) metres ENU at the
    local times tau = u T, and tau (k, n) s (``evaluate(coeffs, u[None] * T[:, None], 0)``)."""
    return _sample_points(kernel_array(coeffs), kernel_array(T_s), kernel_array(u))


class PackedTimelines:
    """Timelines one after the other for the compiled test: segment i of timeline m is row
    ``offsets[m] + i`` of t0_s (N,), T_s (N,), coeffs (N, 3, 6), box_lo / box_hi (N, 3) (the
    segments' Bernstein boxes, ``Timeline.box_between``'s)."""

    def __init__(self, timelines: list[Timeline]) -> None:
        self.timelines = tuple(timelines)
        lens = [len(tl.T_s) for tl in timelines]
        self.offsets: IntArray = np.concatenate([[0], np.cumsum(lens)]).astype(np.int64)
        used = [tl for tl in timelines if len(tl.T_s)]
        if used:
            boxes = [tl.segment_boxes() for tl in used]
            self.t0_s = kernel_array(np.concatenate([tl.t0_s for tl in used]))
            self.T_s = kernel_array(np.concatenate([tl.T_s for tl in used]))
            self.coeffs = kernel_array(np.concatenate([tl.coeffs for tl in used]))
            self.box_lo = kernel_array(np.concatenate([b[0] for b in boxes]))
            self.box_hi = kernel_array(np.concatenate([b[1] for b in boxes]))
        else:
            self.t0_s = np.zeros(0)
            self.T_s = np.zeros(0)
            self.coeffs = np.zeros((0, 3, 6))
            self.box_lo = np.zeros((0, 3))
            self.box_hi = np.zeros((0, 3))

    def holds(self, timelines: list[Timeline]) -> bool:
        """Whether these are the very timelines packed (identity, in order)."""
        return len(timelines) == len(self.timelines) and all(
            a is b for a, b in zip(timelines, self.timelines, strict=True))


def keepout_rows(keepouts: list[Keepout]) -> FloatArray:
    """(q, 4): each keep-out column's x, y, z_low, z_high."""
    out = np.empty((len(keepouts), 4))
    for r, ko in enumerate(keepouts):
        out[r, 0], out[r, 1] = float(ko.xy[0]), float(ko.xy[1])
        out[r, 2], out[r, 3] = ko.z_low_m, ko.z_high_m
    return out


@njit
def _searchsorted_right(a: FloatArray, lo: int, hi: int, x: float) -> int:
    """How many of a[lo:hi] (sorted) are <= x (``np.searchsorted(side="right")``), NaN last."""
    left, right = lo, hi
    while left < right:
        mid = (left + right) // 2
        if a[mid] <= x or x != x:
            left = mid + 1
        else:
            right = mid
    return left - lo


@njit
def _sampled_bounds(pts: FloatArray, clear: FloatArray, tau: FloatArray, t0: FloatArray,
                    T: FloatArray, step: FloatArray, rel: FloatArray, err: float,
                    clr_min: float, sep_min: float, need_sep: float,
                    box_margin: float, offsets: IntArray, tl_t0: FloatArray, tl_T: FloatArray,
                    tl_coeffs: FloatArray, tl_lo: FloatArray, tl_hi: FloatArray,
                    ko: FloatArray) -> tuple[BoolArray, FloatArray, FloatArray]:
    k, n = tau.shape
    clr = np.empty(k)
    for i in range(k):
        m = math.inf
        for s in range(n - 1):
            b = ((clear[i, s] - err) + (clear[i, s + 1] - err) - step[i]) / 2
            m = _np_minimum(m, b)
        clr[i] = m
    # the far screen (SafetyChecker._near_others): the points' box, the batch's time window
    plo = np.empty(3)
    phi = np.empty(3)
    for d in range(3):
        lo_d = pts[0, 0, d]
        hi_d = pts[0, 0, d]
        for i in range(k):
            for s in range(n):
                lo_d = _np_minimum(lo_d, pts[i, s, d])
                hi_d = _np_maximum(hi_d, pts[i, s, d])
        plo[d] = lo_d
        phi[d] = hi_d
    t_lo = t0[0]
    t_hi = t0[0] + T[0]
    step_max = step[0]
    for i in range(k):
        t_lo = _np_minimum(t_lo, t0[i])
        t_hi = _np_maximum(t_hi, t0[i] + T[i])
        step_max = _np_maximum(step_max, step[i])
    need = need_sep + step_max + box_margin  # as SafetyChecker._near_others adds them
    far = math.inf
    dist = np.empty((k, n))
    for i in range(k):  # element by element: a slice assignment takes seconds to compile
        for s in range(n):
            dist[i, s] = math.inf
    for m in range(offsets.shape[0] - 1):
        a, e = offsets[m], offsets[m + 1]
        nseg = e - a
        if nseg == 0 or t_hi < 0.0:
            continue
        i0 = _clip_index(_searchsorted_right(tl_t0, a, e, _py_max(t_lo, 0.0)) - 1, 0, nseg - 1)
        i1 = _clip_index(_searchsorted_right(tl_t0, a, e, t_hi) - 1, i0, nseg - 1)
        g2 = 0.0
        for d in range(3):
            blo = tl_lo[a + i0, d]
            bhi = tl_hi[a + i0, d]
            for r in range(a + i0 + 1, a + i1 + 1):
                blo = _np_minimum(blo, tl_lo[r, d])
                bhi = _np_maximum(bhi, tl_hi[r, d])
            gd = _np_maximum(0.0, _np_maximum(blo - phi[d], plo[d] - bhi))
            g2 += gd * gd
        g = math.sqrt(g2)
        if g >= need:
            far = g if g < far else far  # Python's min(far, g)
            continue
        # near: sampled distance at the same mission times (Timeline.positions)
        for i in range(k):
            for s in range(n):
                t = t0[i] + tau[i, s]
                if not (t >= 0.0):
                    continue
                j = _searchsorted_right(tl_t0, a, e, t) - 1
                j = _clip_index(j, 0, nseg - 1)
                r = a + j
                lt = t - tl_t0[r]
                lt = _np_minimum(_np_maximum(lt, 0.0), tl_T[r])  # np.clip
                sq = 0.0
                for d in range(3):
                    q = 0.0
                    for c in range(5, -1, -1):
                        q = q * lt + tl_coeffs[r, d, c]
                    dd = pts[i, s, d] - q
                    sq += dd * dd
                dist[i, s] = _np_minimum(dist[i, s], math.sqrt(sq))
    for r in range(ko.shape[0]):
        for i in range(k):
            for s in range(n):
                dx = pts[i, s, 0] - ko[r, 0]
                dy = pts[i, s, 1] - ko[r, 1]
                dxy = math.sqrt(dx * dx + dy * dy)
                z = pts[i, s, 2]
                dz = _np_maximum(0.0, _np_maximum(ko[r, 2] - z, z - ko[r, 3]))
                dist[i, s] = _np_minimum(dist[i, s], math.hypot(dxy, dz))
    sep = np.empty(k)
    ok = np.empty(k, dtype=np.bool_)
    for i in range(k):
        m = math.inf
        for s in range(n - 1):
            m = _np_minimum(m, (dist[i, s] + dist[i, s + 1] - rel[i]) / 2)
        sep[i] = _np_minimum(m, far - step[i])
        ok[i] = (clr[i] >= clr_min) & (sep[i] >= sep_min)
    return ok, clr, sep


def sampled_bounds(pts: FloatArray, clearance_m: FloatArray, tau_s: FloatArray,
                   t0_s: FloatArray, T_s: FloatArray, step_m: FloatArray, rel_m: FloatArray,
                   err_m: float, clr_min_m: float, sep_min_m: float, need_sep_m: float,
                   box_margin_m: float,
                   others: PackedTimelines, keepouts: FloatArray
                   ) -> tuple[BoolArray, FloatArray, FloatArray]:
    """The sampled test's (ok, clearance, separation) bounds per segment (k,) from the sampled
    positions pts (k, n, 3), their clearance look-ups (k, n) and local times tau (k, n), the
    segments' start times t0 (k,), durations T (k,), the travel bounds between samples step
    (own) and rel (relative to another vehicle) (k,), the field's error bound, the thresholds
    and the far screen's reach without the largest step (``SafetyChecker._near_others``)."""
    c = kernel_array
    return _sampled_bounds(c(pts), c(clearance_m), c(tau_s), c(t0_s), c(T_s), c(step_m), c(rel_m),
                           float(err_m), float(clr_min_m), float(sep_min_m), float(need_sep_m),
                           float(box_margin_m),
                           others.offsets, others.t0_s, others.T_s, others.coeffs,
                           others.box_lo, others.box_hi, keepouts)


__all__ = ["PackedTimelines", "keepout_rows", "sample_points", "sampled_bounds"]
