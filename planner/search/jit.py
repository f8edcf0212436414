"""How the search's compiled kernels are compiled (numba): ``njit``, numba's ``njit`` with
``nogil=True`` (a kernel runs beside the search's gain worker thread, planner.search.gain_ahead)
and ``cache=True`` (the machine code is written to __pycache__ beside the kernel's module, or to
numba's user-wide cache directory when that is read-only, and loaded by later processes instead
of compiling again). Where no cache location is writable at all numba refuses ``cache=True``;
the kernel is then compiled in each process (a WARNING says so), never an error. No fast-math:
the kernels compute the same bits as their numpy twins (see their modules).
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from typing import Any, Literal, TypeVar, cast

import numba
import numpy as np
from numpy.typing import DTypeLike, NDArray

from planner.arrays import FloatArray

log = logging.getLogger(__name__)

F = TypeVar("F", bound=Callable[..., object])
_warned = False  # one WARNING per process for kernels that cannot be cached (the rest DEBUG)


def njit(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)``, or without the cache where none can be written."""
    try:
        out = numba.njit(cache=True, nogil=True)(fn)
    except RuntimeError as exc:  # numba: "cannot cache function ...: no locator available"
        global _warned
        log.log(logging.DEBUG if _warned else logging.WARNING,
                "compiled kernel %s is not cached (%s): compiled in each process",
                fn.__qualname__, exc)
        _warned = True
        out = numba.njit(nogil=True)(fn)
    return cast(F, out)


_REQUIREMENTS: tuple[Literal["C"], Literal["A"], Literal["W"]] = ("C", "A", "W")
_FLOAT64 = np.dtype(np.float64)


def kernel_ready(x: object, dtype: DTypeLike) -> NDArray[Any]:
    """x as a C-contiguous, aligned, writeable array of ``dtype`` (a copy only where it is not
    one): ``np.require(x, dtype, ("C", "A", "W"))``, whose result it is, with the case where
    x already is one (nearly every call of the planner's kernels) tested first by its flags
    (0.5 us instead of np.require's 3-4 us: ~137 000 calls a town plan)."""
    if type(x) is np.ndarray and x.dtype == dtype:
        flags = x.flags
        if flags.c_contiguous and flags.aligned and flags.writeable:
            return x
    return np.require(x, dtype, _REQUIREMENTS)


def reference_kernel_ready(x: object, dtype: DTypeLike) -> NDArray[Any]:
    """``kernel_ready``'s twin: numpy's own ``np.require``."""
    return np.require(x, dtype, _REQUIREMENTS)


def kernel_array(x: object) -> FloatArray:
    """x as a C-contiguous, aligned, writeable float64 array (a copy only where it is not one):
    numba compiles a kernel once per argument type, and a read-only or strided view is another
    type (another compilation, seconds on a cold cache). ``kernel_ready`` with float64."""
    return kernel_ready(x, _FLOAT64)


__all__ = ["kernel_array", "kernel_ready", "njit", "reference_kernel_ready"]
