"""``planner.search.jit.kernel_ready`` (the compiled kernels' argument check, issue 13 part 2:
planning time) against its twin ``reference_kernel_ready`` (numpy's ``np.require``): the same
array, dtype, flags and bytes for arrays that already qualify (returned as they are, the same
object, as np.require returns them) and for those that do not (strided, read-only, Fortran
order, another dtype, lists, a subclass), so a kernel sees one specialisation either way."""

from __future__ import annotations

from typing import Any

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.search import kernel_array, kernel_ready, reference_kernel_ready

DTYPES = [np.float64, np.float32, np.int64, np.int32]


class _Sub(np.ndarray):
    """An ndarray subclass (np.require keeps it; kernel_ready must too)."""


def _variant(base: np.ndarray, how: str) -> Any:
    """base as the planner's callers may pass it."""
    if how == "plain":
        return base
    if how == "strided":
        return base[::2]
    if how == "read_only":
        out = base.copy()
        out.flags.writeable = False
        return out
    if how == "fortran":
        return np.asfortranarray(base.reshape(-1, 1).repeat(2, axis=1))
    if how == "list":
        return base.tolist()
    if how == "subclass":
        return base.view(_Sub)
    if how == "unaligned":
        raw = np.zeros(base.nbytes + 1, dtype=np.uint8)
        out = raw[1:].view(base.dtype)
        out[:] = base
        return out
    raise ValueError(how)


@settings(max_examples=200, deadline=None)
@given(src=st.sampled_from(DTYPES), want=st.sampled_from(DTYPES),
       n=st.integers(0, 12), seed=st.integers(0, 2**32 - 1),
       how=st.sampled_from(["plain", "strided", "read_only", "fortran", "list", "subclass",
                            "unaligned"]))
def test_kernel_ready_is_np_require(src: type, want: type, n: int, seed: int,
                                    how: str) -> None:
    base = (np.random.default_rng(seed).normal(size=n) * 100).astype(src)
    x = _variant(base, how)
    got, ref = kernel_ready(x, want), reference_kernel_ready(x, want)
    assert type(got) is type(ref)
    assert got.dtype == ref.dtype and got.shape == ref.shape
    assert got.flags.c_contiguous and got.flags.aligned and got.flags.writeable
    assert got.tobytes() == ref.tobytes()
    assert (got is x) == (ref is x)  # no copy exactly where numpy makes none


def test_an_array_that_qualifies_is_returned_as_it_is() -> None:
    x = np.arange(6.0)
    assert kernel_array(x) is x and kernel_ready(x, np.float64) is x
    y = kernel_array(x[::2])  # a strided view is copied into one that qualifies
    assert y is not x and y.flags.c_contiguous and y.tolist() == [0.0, 2.0, 4.0]
