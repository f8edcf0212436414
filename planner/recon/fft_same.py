"""2-D convolution by FFT, "same" size, for the loss map (planner.recon.rlm), without importing
scipy.signal (0.6 s of CPU at import, every planning process). ``fft_convolve_same`` does what
``scipy.signal.fftconvolve(a, b, mode="same")`` does for real 2-D arrays, step by step (zero
padding to the full size rounded up to a fast FFT length, rfftn, product, irfftn, the full
result cut to it and centred), so the values are the same bit for bit (tested against it).
"""

from __future__ import annotations

import numpy as np
from scipy import fft as sp_fft

from planner.arrays import FloatArray


def fft_convolve_same(a: FloatArray, b: FloatArray) -> FloatArray:
    """a (n0, n1) * b (m0, m1), both real float64 -> (n0, n1), centred with respect to the
    full (n0 + m0 - 1, n1 + m1 - 1) convolution (a side of 1: scipy.signal's own)."""
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    if a.ndim != 2 or b.ndim != 2:
        raise ValueError(f"fft_convolve_same: 2-D arrays, got {a.shape}, {b.shape}")
    if min(*a.shape, *b.shape) < 2:  # scipy skips the FFT along such an axis: let it
        from scipy.signal import fftconvolve

        return np.asarray(fftconvolve(a, b, mode="same"), dtype=np.float64)
    axes = [0, 1]
    shape = [a.shape[i] + b.shape[i] - 1 for i in axes]
    fshape = [sp_fft.next_fast_len(shape[i], True) for i in axes]
    ret = sp_fft.irfftn(sp_fft.rfftn(a, fshape, axes=axes) * sp_fft.rfftn(b, fshape, axes=axes),
                        fshape, axes=axes)
    ret = ret[: shape[0], : shape[1]]
    start = [(ret.shape[i] - a.shape[i]) // 2 for i in axes]
    out: FloatArray = ret[start[0]:start[0] + a.shape[0], start[1]:start[1] + a.shape[1]].copy()
    return out


__all__ = ["fft_convolve_same"]
