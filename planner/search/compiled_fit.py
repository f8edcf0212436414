"""The search's time fit of quintic hops as one compiled loop (numba): ``fit_segments`` of
planner.search.kernels (nominal time, boundary-value quintic, sampled limit check, stretch by
``grow`` until within the limits) for a batch of rows, without numpy's fixed cost per call on the
search's small batches (a numpy fit is ~20 array calls per stretch).

**The same bits as the numpy twin** (``planner.search.kernels.fit_segments``, which stays the
reference; tests/test_compiled_kernels.py compares them on random inputs, exactly): every value
is formed by the same IEEE operations in the same order as numpy forms it:

- ``T**3``, ``T**4``, ``T**5`` and the powers ``T**(-2..4)`` of ``scaled_limits`` are C ``pow``
  in numpy (an array or integer exponent other than 2 and -1), and ``math.pow`` (C ``pow``)
  here, the exponent a run-time float so that LLVM does not rewrite it; ``T * T`` and ``x**2``
  (numpy: ``square``) are products;
- numpy's reductions over the short axes here (3 coordinates, 6 coefficients) add in index order,
  as the loops here do; a maximum compared with a bound is "every sample within the bound"
  (a NaN fails both);
- no fast-math: LLVM neither reassociates nor fuses a multiply and an add (FMA) without it.

Compiled with ``cache=True`` (the machine code is kept in __pycache__ beside this module, or
numba's user-wide cache when that is read-only; ``planner.search.jit``) and ``nogil=True`` (it runs
beside the search's gain worker thread, planner.search.gain_ahead).
"""

from __future__ import annotations

import math

import numpy as np

from planner.arrays import BoolArray, FloatArray
from planner.params import VehicleLimits
from planner.search.jit import kernel_array, njit
from planner.search.kernels import LIMIT_MARGIN, LIMIT_SAMPLES, NOMINAL_MIN_S, _limit_bases

#: the exponents -2 .. 4 of T that the limit check scales the coefficients by, then 3, 4, 5 of
#: the quintic's solve (floats: ``pow``, as numpy calls it)
_EXPONENTS = np.array([-2.0, -1.0, 0.0, 1.0, 2.0, 3.0, 4.0, 3.0, 4.0, 5.0])


@njit
def _np_maximum(a: float, b: float) -> float:
    """``np.maximum`` of two floats (a NaN wins; of two equal values, a)."""
    return a if (a >= b or a != a) else b


@njit
def _fit_rows(p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray, v1: FloatArray,
              speeds: FloatArray, min_s: float, b1: FloatArray, b2: FloatArray,
              powers: FloatArray, bounds: FloatArray, grow: float, tries: int
              ) -> tuple[FloatArray, FloatArray, BoolArray]:
    """Row by row: the quintic from (p0, v0, a0) to (p1, v1, 0) over its nominal time
    (``nominal_time`` with speeds (v_xy, v_up, v_down) at the fraction, at least min_s),
    stretched by grow (up to ``tries`` times) until within the limits. bounds: (v_xy^2, v_up,
    v_down, a^2) as ``within_limits`` compares them. -> coeffs (k, 3, 6), T (k,), ok (k,)."""
    k = p0.shape[0]
    n = b1.shape[1]
    coeffs = np.empty((k, 3, 6))
    T_out = np.empty(k)
    ok_out = np.zeros(k, dtype=np.bool_)
    c = np.empty((3, 6))
    pw = np.empty(7)
    vel = np.empty((3, n))
    acc = np.empty((3, n))
    for i in range(k):
        dx = p1[i, 0] - p0[i, 0]
        dy = p1[i, 1] - p0[i, 1]
        dz = p1[i, 2] - p0[i, 2]
        t_xy = math.sqrt(dx * dx + dy * dy) / speeds[0]
        t_z = dz / speeds[1] if dz >= 0 else -dz / speeds[2]
        T = _np_maximum(_np_maximum(t_xy, t_z), min_s)
        for attempt in range(tries + 1):
            if attempt > 0:
                T = T * grow
            T2 = T * T
            T3 = math.pow(T, powers[7])
            T4 = math.pow(T, powers[8])
            T5 = math.pow(T, powers[9])
            for d in range(3):
                c2 = a0[i, d] / 2.0
                dp = p1[i, d] - p0[i, d] - v0[i, d] * T - c2 * T2
                dv = v1[i, d] - v0[i, d] - a0[i, d] * T
                da = 0.0 - a0[i, d]
                c[d, 0] = p0[i, d]
                c[d, 1] = v0[i, d]
                c[d, 2] = c2
                c[d, 3] = (10 * dp - 4 * dv * T + 0.5 * da * T2) / T3
                c[d, 4] = (-15 * dp + 7 * dv * T - da * T2) / T4
                c[d, 5] = (6 * dp - 3 * dv * T + 0.5 * da * T2) / T5
            for j in range(7):
                pw[j] = math.pow(T, powers[j])
            for d in range(3):
                for s in range(n):
                    sv = 0.0
                    sa = 0.0
                    for j in range(6):
                        sv += (c[d, j] * pw[j + 1]) * b1[j, s]
                        sa += (c[d, j] * pw[j]) * b2[j, s]
                    vel[d, s] = sv
                    acc[d, s] = sa
            good = True
            for s in range(n):
                if not (vel[0, s] * vel[0, s] + vel[1, s] * vel[1, s] <= bounds[0]):
                    good = False
                if not (vel[2, s] <= bounds[1]):
                    good = False
                if not (-vel[2, s] <= bounds[2]):
                    good = False
                if not (acc[0, s] * acc[0, s] + acc[1, s] * acc[1, s]
                        + acc[2, s] * acc[2, s] <= bounds[3]):
                    good = False
            if good or attempt == tries:
                # element by element: a slice assignment takes seconds to compile
                for d in range(3):
                    for j in range(6):
                        coeffs[i, d, j] = c[d, j]
                T_out[i] = T
                ok_out[i] = good
                break
    return coeffs, T_out, ok_out


def fit_segments_jit(p0: FloatArray, v0: FloatArray, a0: FloatArray, p1: FloatArray,
                     v1: FloatArray, limits: VehicleLimits, fraction: float, grow: float = 1.25,
                     tries: int = 10) -> tuple[FloatArray, FloatArray, BoolArray]:
    """``planner.search.kernels.fit_segments`` compiled: the same arguments and the same
    result, bit for bit (module docstring). All (k, 3). -> coeffs (k, 3, 6), T_s (k,), ok (k,)."""
    b1, b2 = _limit_bases(LIMIT_SAMPLES)
    vmax, amax = LIMIT_MARGIN * limits.v_xy_mps, LIMIT_MARGIN * limits.a_max_mps2
    bounds = np.array([vmax * vmax, LIMIT_MARGIN * limits.v_up_mps,
                       LIMIT_MARGIN * limits.v_down_mps, amax * amax])
    speeds = np.array([fraction * limits.v_xy_mps, fraction * limits.v_up_mps,
                       fraction * limits.v_down_mps])
    c = kernel_array
    return _fit_rows(c(p0), c(v0), c(a0), c(p1), c(v1), speeds, float(NOMINAL_MIN_S), c(b1),
                     c(b2), _EXPONENTS, bounds, float(grow), max(int(tries), 0))


__all__ = ["fit_segments_jit"]
