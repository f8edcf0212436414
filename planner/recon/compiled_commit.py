"""The stores of ``ReconState.commit`` compiled (numba, planner.search.jit): what a committed
view writes into the state once its pair terms are known (issue 13 part 2, planning time).

A commit adds the view's w terms to the h0 of the observations it pairs with (``acc[lin] +=
w``), raises h at its points (``h[idx] += dh``), stores its own observation in the next free slot
of each point that has one (u, d, cos theta, view id, h0 = dh) and counts the view at every
point. In numpy these are about a dozen fancy-index reads and writes of a few hundred to a few
thousand elements each (~0.15 ms a commit; town's plan makes ~2300 commits); the kernel does
them in one pass. The same bits by construction: every store is a copy or one IEEE addition
(float32 w widened to float64 as numpy's mixed addition widens it; each flat slot in ``lin``
and each point in ``idx`` appears once, so the order of the additions is that of numpy's).
``reference_store_commit`` is the numpy form (``tests/test_compiled_commit.py``: the state's
bytes equal after random commits).

Array contracts (n points, m slots per point, p points seen, T pairs): acc (n, m) float64, h (n,)
float64, obs_u (n, m, 3) float32, obs_d, obs_cos (n, m) float32, obs_view (n, m) int32, count
(n,) int32 (stored observations), seen (n,) int32; lin (T,) int64 flat indices into (n, m); w
(T,) float32; idx (p,) int64 distinct; dh (p,) float64; slots (p,) int32 (the slot to store in,
-1: none); u (p, 3), d (p,), cos_t (p,) float32. All C-contiguous and writeable (numba
compiles one specialisation per argument type: ``kernel_ready``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

from planner.search.jit import kernel_ready, njit

_Arr = NDArray[Any]


@njit
def _store(acc: _Arr, h: _Arr, obs_u: _Arr, obs_d: _Arr, obs_cos: _Arr, obs_view: _Arr, count: _Arr,
           seen: _Arr, lin: _Arr, w: _Arr, idx: _Arr, dh: _Arr, slots: _Arr, u: _Arr, d: _Arr,
           cos_t: _Arr, view_id: int) -> None:
    acc_flat = acc.reshape(-1)
    for k in range(lin.shape[0]):
        j = lin[k]
        acc_flat[j] = acc_flat[j] + np.float64(w[k])
    for i in range(idx.shape[0]):
        p = idx[i]
        h[p] = h[p] + dh[i]
    for i in range(idx.shape[0]):
        s = slots[i]
        if s >= 0:
            p = idx[i]
            obs_u[p, s, 0] = u[i, 0]
            obs_u[p, s, 1] = u[i, 1]
            obs_u[p, s, 2] = u[i, 2]
            obs_d[p, s] = d[i]
            obs_cos[p, s] = cos_t[i]
            obs_view[p, s] = view_id
            acc[p, s] = dh[i]
            count[p] += 1
    for i in range(idx.shape[0]):
        seen[idx[i]] += 1


def store_commit(acc: _Arr, h: _Arr, obs_u: _Arr, obs_d: _Arr, obs_cos: _Arr, obs_view: _Arr,
                 count: _Arr, seen: _Arr, lin: _Arr, w: _Arr, idx: _Arr, dh: _Arr, slots: _Arr,
                 u: _Arr, d: _Arr, cos_t: _Arr, view_id: int) -> None:
    """Write a committed view into the state arrays, in place (see the module docstring).
    The state arrays are the ReconState's own (C-contiguous, writeable); the view's are made so
    where they are not (a copy)."""
    _store(acc, h, obs_u, obs_d, obs_cos, obs_view, count, seen,
           kernel_ready(lin, np.int64), kernel_ready(w, np.float32),
           kernel_ready(idx, np.int64), kernel_ready(dh, np.float64),
           kernel_ready(slots, np.int32), kernel_ready(u, np.float32),
           kernel_ready(d, np.float32), kernel_ready(cos_t, np.float32), int(view_id))


def reference_store_commit(acc: _Arr, h: _Arr, obs_u: _Arr, obs_d: _Arr, obs_cos: _Arr,
                           obs_view: _Arr, count: _Arr, seen: _Arr, lin: _Arr, w: _Arr, idx: _Arr,
                           dh: _Arr, slots: _Arr, u: _Arr, d: _Arr, cos_t: _Arr,
                           view_id: int) -> None:
    """``store_commit``'s twin: the numpy stores ``ReconState.commit`` made before it."""
    flat = acc.reshape(-1)
    flat[lin] += w  # each (point, slot) once: the earlier views' h0
    h[idx] += dh
    st = np.flatnonzero(slots >= 0)
    si, ss = idx[st], slots[st]
    obs_u[si, ss] = u[st]
    obs_d[si, ss] = d[st]
    obs_cos[si, ss] = cos_t[st]
    obs_view[si, ss] = view_id
    acc[si, ss] = dh[st]
    count[si] += 1
    seen[idx] += 1


def state_ready(*arrays: _Arr) -> bool:
    """True when every state array is C-contiguous and writeable (the kernel writes in place;
    a copy would lose the writes): else ``ReconState.commit`` takes the numpy form."""
    return all(a.flags.c_contiguous and a.flags.writeable and a.flags.aligned for a in arrays)


__all__ = ["reference_store_commit", "state_ready", "store_commit"]
