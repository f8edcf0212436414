"""Polynomial helpers for the quintic trajectories: derivatives, evaluation, exact maxima,
Hermite patches and jerk Gram matrices. Coefficients are ascending (c0 + c1 t + ...)."""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import FloatArray


def _ff(i: int, k: int) -> float:
    """Falling factorial i (i-1) ... (i-k+1)."""
    return float(math.prod(range(i - k + 1, i + 1))) if k <= i else 0.0


@functools.lru_cache(maxsize=64)
def _deriv_factors(n: int, order: int) -> FloatArray:
    return np.array([_ff(i + order, order) for i in range(n - order)])


def deriv_coeffs(c: FloatArray, order: int) -> FloatArray:
    """Coefficients (..., n) ascending -> coefficients of the order-th derivative (..., n)."""
    n = c.shape[-1]
    out = np.zeros_like(c)
    if order >= n:
        return out
    out[..., : n - order] = c[..., order:] * _deriv_factors(n, order)
    return out


def polyval(c: FloatArray, x: ArrayLike) -> FloatArray:
    """Horner: c (..., n) ascending, x broadcastable to c[..., 0] -> values."""
    x = np.asarray(x, dtype=np.float64)
    out = np.zeros(np.broadcast_shapes(c.shape[:-1], np.shape(x)))
    for i in range(c.shape[-1] - 1, -1, -1):
        out = out * x + c[..., i]
    return out


def poly_sq_sum(a: FloatArray) -> FloatArray:
    """a (P, K, n) -> coefficients (P, 2n-1) of sum_k a_k(s)^2."""
    p, _, n = a.shape
    out = np.zeros((p, 2 * n - 1))
    for i in range(n):
        out[:, i:i + n] += np.einsum("pk,pkj->pj", a[:, :, i], a)
    return out


def scale_to_unit(c: FloatArray, T: FloatArray) -> FloatArray:
    """Coefficients in tau over [0, T] (P, ..., n) -> in s = tau / T over [0, 1]."""
    n = c.shape[-1]
    pw = np.asarray(T, dtype=float).reshape((-1,) + (1,) * (c.ndim - 1)) ** np.arange(n)
    return c * pw


def poly_max_unit(c: ArrayLike) -> tuple[FloatArray, FloatArray]:
    """Exact maximum of each polynomial c (P, n) (ascending, in s) over s in [0, 1].

    Candidates are 0, 1/2, 1 and the real roots of the derivative (eigenvalues of the companion
    matrix, batched by effective degree); roots with a small imaginary part are kept (projected
    on the real axis and clipped) so double roots are never lost. Returns (max (P,), s_at (P,)).
    """
    c = np.atleast_2d(np.asarray(c, dtype=np.float64))
    p, n = c.shape
    d = c[:, 1:] * np.arange(1, n)
    scale = np.max(np.abs(d), axis=1, keepdims=True)
    sig = np.abs(d) > 1e-12 * np.maximum(scale, 1e-300)
    deg = np.where(sig.any(axis=1), n - 2 - np.argmax(sig[:, ::-1], axis=1), 0)
    cands = np.zeros((p, 3 + max(n - 2, 0)))
    cands[:, 1] = 0.5
    cands[:, 2] = 1.0
    for k in np.unique(deg):
        if k < 1:
            continue
        rows = np.nonzero(deg == k)[0]
        dk = d[rows, : k + 1]
        comp = np.zeros((rows.size, k, k))
        if k > 1:
            comp[:, 1:, :-1] = np.eye(k - 1)
        comp[:, :, -1] = -dk[:, :k] / dk[:, k:k + 1]
        ev = np.linalg.eigvals(comp)
        ok = np.abs(ev.imag) <= 1e-5 * (1.0 + np.abs(ev.real))
        ok &= np.isfinite(ev.real)
        cands[rows[:, None], 3 + np.arange(k)] = np.where(ok, np.clip(ev.real, 0.0, 1.0), 0.0)
    vals = polyval(c[:, None, :], cands)
    j = np.argmax(vals, axis=1)
    r = np.arange(p)
    return vals[r, j], cands[r, j]


def shift_coeffs(c: FloatArray, delta: FloatArray) -> FloatArray:
    """c (P, K, n) in tau -> coefficients in u = tau - delta (P,), i.e. p(u + delta)."""
    n = c.shape[-1]
    out = np.zeros_like(c)
    dl = np.asarray(delta, dtype=float)[:, None]
    for j in range(n):
        for i in range(j, n):
            out[..., j] += c[..., i] * (math.comb(i, j) * dl ** (i - j))
    return out


# ----------------------------------------------------------------------------- Hermite / energy

_HERM_K = np.array([[-10, -6, -1.5, 10, -4, 0.5], [15, 8, 1.5, -15, 7, -1],
                    [-6, -3, -0.5, 6, -3, 0.5]])
_HERM_P = -np.array([[3, 2, 1, 3, 2, 1], [4, 3, 2, 4, 3, 2], [5, 4, 3, 5, 4, 3]], dtype=float)
_KNOT_POW = np.array([0, 1, 2, 0, 1, 2], dtype=float)


def hermite_matrix(T: FloatArray) -> FloatArray:
    """(m,) segment times -> (m, 6, 6) map from [p0, v0, a0, p1, v1, a1] to c0..c5."""
    T = np.asarray(T, dtype=float).reshape(-1)
    m = np.zeros((T.size, 6, 6))
    m[:, 0, 0] = 1.0
    m[:, 1, 1] = 1.0
    m[:, 2, 2] = 0.5
    m[:, 3:, :] = _HERM_K * T[:, None, None] ** _HERM_P
    return m


def knot_energy_matrix(T: FloatArray) -> FloatArray:
    """(m,) -> (m, 6, 6) H with segment jerk energy z^T H z, z = [p0, v0, a0, p1, v1, a1].

    Time scaling: H(T) = T^-5 S H(1) S with S = diag(1, T, T^2, 1, T, T^2).
    """
    T = np.asarray(T, dtype=float).reshape(-1)
    sv = T[:, None] ** _KNOT_POW
    return _H1 * (sv[:, :, None] * sv[:, None, :]) / T[:, None, None] ** 5


def jerk_gram(T: FloatArray) -> FloatArray:
    """(m,) -> (m, 6, 6) Q with integral_0^T jerk^2 = c^T Q c for quintic coefficients c."""
    T = np.asarray(T, dtype=float)
    q = np.zeros((T.size, 6, 6))
    q[:, 3, 3] = 36 * T
    q[:, 3, 4] = q[:, 4, 3] = 72 * T**2
    q[:, 3, 5] = q[:, 5, 3] = 120 * T**3
    q[:, 4, 4] = 192 * T**3
    q[:, 4, 5] = q[:, 5, 4] = 360 * T**4
    q[:, 5, 5] = 720 * T**5
    return q


# Jerk Gram of the unit Hermite patch (knot_energy_matrix scales it by the segment time).
_M1 = hermite_matrix(np.ones(1))[0]
_H1 = _M1.T @ jerk_gram(np.ones(1))[0] @ _M1
