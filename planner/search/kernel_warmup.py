"""Loading the search's compiled kernels beside the planner's preparation: ``KernelWarmup``.

A process's first call of a numba kernel costs about a second even when its machine code is
cached (importing numba, building its typing and code-generation contexts, loading the cache;
0.5-1.3 s measured at load 3-10), and on a cold cache the compilation itself (~5 s). That is
work on the planning thread's critical path unless it is done while the thread is busy with
something that leaves the interpreter to another thread: the preparation (ray casts, distance
transform; planner.mission.prep) is mostly numpy, scipy and embree, which release the GIL.
``KernelWarmup`` calls every compiled kernel once on tiny inputs in a thread of its own and is
joined when the planning call ends (``close``; an error in it is raised there). Results are not
affected: a kernel computes the same bits whichever thread loaded it.
"""

from __future__ import annotations

import threading

import numpy as np

from planner.params import VehicleLimits


def warm_kernels(limits: VehicleLimits) -> None:
    """Call each compiled kernel once on tiny inputs (loads or compiles it)."""
    from planner.recon.compiled_commit import store_commit
    from planner.recon.compiled_fov import fov_all32, fov_one
    from planner.recon.compiled_geometry import set_geometry, unit_to_view
    from planner.recon.compiled_pairs import pair_inputs, pair_products, slot_inputs, slot_sums
    from planner.recon.compiled_range import range_pairs, ray_inputs
    from planner.scene.compiled_clearance import trilinear_clearance
    from planner.scene.compiled_field import mark_nodes, signed_field
    from planner.search.compiled_fit import fit_segments_jit
    from planner.search.compiled_safety import (
        PackedTimelines,
        keepout_rows,
        sample_points,
        sampled_bounds,
    )
    from planner.search.kernels import Keepout, Timeline

    p = np.zeros((1, 3))
    # the clearance field's first: the preparation builds it while this thread runs
    marked = np.zeros((2, 2, 2), dtype=bool)
    mark_nodes(marked, p, p[0], 1.0)
    signed_field(marked, marked, 1.0)
    # then the visibility's range test: the preparation's first batch of view sets needs it
    z1 = np.zeros(1, dtype=np.int64)
    range_pairs(p, z1, p, p, z1, 1.0, 0.0)
    ray_inputs(p, z1, p, z1, p[0])
    off32, d32, _ = set_geometry(p, p, z1, p[0])
    unit_to_view(off32, d32)
    f1 = np.ones(1, dtype=np.float32)
    _, _, cos_a, w3, cmin = pair_inputs(np.ones((1, 1, 3), dtype=np.float32), f1.reshape(1, 1),
                                        f1.reshape(1, 1), np.zeros(1, dtype=np.int64),
                                        np.ones((1, 3), dtype=np.float32), f1, f1,
                                        np.ones(1, dtype=np.int32), 1, 1.0)
    pair_products(cos_a, w3, w3, cmin)
    cos_a, w3, cmin = slot_inputs(np.ones((1, 1, 3), dtype=np.float32), f1.reshape(1, 1),
                                  f1.reshape(1, 1), np.zeros(1, dtype=np.int64),
                                  np.ones((1, 3), dtype=np.float32), f1, f1,
                                  np.ones(1, dtype=np.int32), 1, 1.0)
    slot_sums(pair_products(cos_a, w3, w3, cmin), np.ones(1, dtype=np.int32))
    store_commit(np.zeros((1, 1)), np.zeros(1), np.zeros((1, 1, 3), dtype=np.float32),
                 np.zeros((1, 1), dtype=np.float32), np.zeros((1, 1), dtype=np.float32),
                 np.zeros((1, 1), dtype=np.int32), np.zeros(1, dtype=np.int32),
                 np.zeros(1, dtype=np.int32), z1, f1, z1, np.zeros(1), np.zeros(1, np.int32),
                 np.ones((1, 3), dtype=np.float32), f1, f1, 0)
    fov_one(p, p[0], p[0], p[0], p[0], 1.0, 1.0)
    one = np.ones(1)
    fov_all32(np.zeros((1, 3), dtype=np.float32), one, one, one, one, 1.0, 1.0)
    trilinear_clearance(np.zeros((2, 2, 2), dtype=np.float32), p, p[0], 1.0)
    coeffs, T_s, _ = fit_segments_jit(p, p, p, p + 1.0, p, limits, 1.0)
    u = np.linspace(0.0, 1.0, 3)
    pts, tau = sample_points(coeffs, T_s, u)
    ones = np.ones(1)
    others = PackedTimelines([Timeline(np.zeros(1), T_s, coeffs)])
    sampled_bounds(pts, np.ones((1, 3)), tau, np.zeros(1), T_s, ones, ones, 0.0, 0.0, 0.0, 0.0,
                   0.0, others, keepout_rows([Keepout(np.zeros(2), 0.0, 1.0)]))


class KernelWarmup:
    """A thread that warms the compiled kernels (``warm_kernels``) from construction until
    ``close`` joins it (and raises what it raised)."""

    def __init__(self, limits: VehicleLimits) -> None:
        self._error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, args=(limits,), name="kernel-warmup",
                                        daemon=True)
        self._thread.start()

    def _run(self, limits: VehicleLimits) -> None:
        try:
            warm_kernels(limits)
        except BaseException as exc:  # handed to close, which raises it
            self._error = exc

    def close(self) -> None:
        """Join the thread; raise its error (once)."""
        self._thread.join()
        error, self._error = self._error, None
        if error is not None:
            raise error


__all__ = ["KernelWarmup", "warm_kernels"]
