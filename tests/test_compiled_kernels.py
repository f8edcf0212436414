"""The search's compiled kernels (numba) against their numpy twins, bit for bit (issue 13 part 2,
planning time):

- ``compiled_fit.fit_segments_jit`` is ``kernels.fit_segments`` (times and limit flags the
  same bytes, coefficients within 4 units in the last place) on random legs, with zero-length
  legs, legs from rest, rows that no stretch brings within the limits, ``tries`` 0 and empty
  batches among them;
- ``SafetyChecker`` compiled (planner.search.compiled_safety) is the numpy test
  (``compiled=False``): the decisions, clearance and separation bounds, the same bytes, for the
  coarse-first and the fine-only test, a start time per segment or one for all, other vehicles
  near (sampled), far (screened by their boxes), not started, empty, and keep-out columns;
- ``jit.njit`` compiles a kernel it cannot cache (no file to cache beside) without the cache,
  with a WARNING;
- the re-planner's and the daemon worker's warm-ups load every kernel in a fresh process.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.search.jit as jit_module
from planner.params import PlannerParams
from planner.search import Keepout, SafetyChecker, Timeline, fit_segments, fit_segments_jit, njit

PARAMS = PlannerParams()
LIM = PARAMS.limits
#: obstacles of the test's clearance field: centres (m) and radius (m)
BALLS_C = np.array([[0.0, 0.0, 10.0], [20.0, 5.0, 13.0], [-10.0, 8.0, 8.0]])
BALL_R_M = 4.0
#: largest distance (units in the last place) between the compiled and numpy coefficients
COEFF_MAX_ULP = 4


def _clearance(p: np.ndarray) -> np.ndarray:
    """Distance to the nearest ball or the ground (z = 0)."""
    d = np.linalg.norm(p[:, None, :] - BALLS_C[None], axis=-1).min(axis=1) - BALL_R_M
    return np.asarray(np.minimum(d, p[:, 2]))


def _legs(rng: np.random.Generator, k: int) -> tuple[np.ndarray, ...]:
    """k random legs (p0, v0, a0, p1, v1), with the edge cases the module docstring names."""
    scale = rng.choice([0.01, 1.0, 10.0, 60.0])
    p0 = rng.normal(size=(k, 3)) * 20.0
    p1 = p0 + rng.normal(size=(k, 3)) * scale
    v0 = rng.normal(size=(k, 3)) * rng.choice([0.0, 1.0, 5.0, 30.0])  # 30: beyond the limits
    v1 = rng.normal(size=(k, 3)) * rng.choice([0.0, 1.0, 5.0])
    a0 = rng.normal(size=(k, 3)) * rng.choice([0.0, 1.0, 4.0])
    if k:
        p1[0] = p0[0]  # a zero-length leg
        v0[-1] = 0.0  # from rest
    return p0, v0, a0, p1, v1


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 30), st.sampled_from([0.5, 0.8, 1.0]),
       st.sampled_from([0, 1, 10]))
def test_the_compiled_fit_is_the_numpy_fit_bit_for_bit(seed: int, k: int, fraction: float,
                                                        tries: int) -> None:
    p0, v0, a0, p1, v1 = _legs(np.random.default_rng(seed), k)
    a = fit_segments(p0, v0, a0, p1, v1, LIM, fraction, tries=tries)
    b = fit_segments_jit(p0, v0, a0, p1, v1, LIM, fraction, tries=tries)
    coeffs_a, coeffs_b = a[0], b[0]
    assert coeffs_a.shape == coeffs_b.shape and coeffs_a.dtype == coeffs_b.dtype
    # numpy dispatches its ufuncs to AVX-512 code where the CPU has it (X86_V4), which rounds
    # some coefficients 1-2 units in the last place apart from LLVM's scalar code; times and
    # limit flags stay the same bytes.
    np.testing.assert_array_max_ulp(coeffs_a, coeffs_b, maxulp=COEFF_MAX_ULP)
    for x, y in zip(a[1:], b[1:], strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        assert x.tobytes() == y.tobytes()


def test_the_compiled_fit_sees_rows_within_and_beyond_the_limits() -> None:
    rng = np.random.default_rng(3)
    oks = np.concatenate([fit_segments_jit(*_legs(rng, 30), LIM, 0.8)[2] for _ in range(20)])
    assert oks.any() and not oks.all()  # both branches of the stretch loop are exercised


#: where a far vehicle flies (m ENU): beyond any test's reach of the batches here
FAR_ENU_M = np.array([300.0, 0.0, 12.0])


def _timeline(rng: np.random.Generator, n_seg: int, t_start_s: float, far: bool) -> Timeline:
    centre = FAR_ENU_M if far else np.array([0.0, 0.0, 12.0])
    p = rng.normal(size=(n_seg + 1, 3)) * 12.0 + centre
    v = rng.normal(size=(n_seg + 1, 3)) * 3.0
    co, T, _ = fit_segments(p[:-1], v[:-1], np.zeros((n_seg, 3)), p[1:], v[1:], LIM, 0.8)
    return Timeline(t_start_s + np.concatenate([[0.0], np.cumsum(T)[:-1]]), T, co)


def _checkers(coarse: bool) -> tuple[SafetyChecker, SafetyChecker]:
    spacing = 2.0 if coarse else None
    out = []
    for compiled in (False, True):
        c = SafetyChecker(_clearance, 0.3, PARAMS, coarse_spacing_m=spacing, compiled=compiled)
        c.coarse_spacing_m = spacing  # None: the fine test only
        out.append(c)
    return out[0], out[1]


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 16), st.booleans(), st.booleans())
def test_the_compiled_safety_test_is_the_numpy_test_bit_for_bit(
        seed: int, k: int, coarse: bool, one_start: bool) -> None:
    rng = np.random.default_rng(seed)
    p0, v0, a0, p1, v1 = _legs(rng, k)
    p0[:, 2] = np.abs(p0[:, 2]) + 2.0
    co, T, _ = fit_segments(p0, v0, np.zeros_like(a0), p1, v1, LIM, 0.8)
    t0: float | np.ndarray = (float(rng.uniform(-5.0, 30.0)) if one_start
                              else rng.uniform(-5.0, 30.0, k))
    others = [_timeline(rng, int(rng.integers(0, 6)), float(rng.uniform(-40.0, 10.0)),
                        bool(rng.integers(0, 2))) for _ in range(int(rng.integers(0, 4)))]
    keepouts = [Keepout(rng.normal(size=2) * 10.0, -1.0, float(rng.uniform(0.0, 20.0)))
                for _ in range(int(rng.integers(0, 3)))]
    numpy_test, compiled_test = _checkers(coarse)
    a = numpy_test.check(co, T, t0, others, keepouts)
    b = compiled_test.check(co, T, t0, others, keepouts)
    for x, y in zip(a, b, strict=True):
        assert x.shape == y.shape and x.dtype == y.dtype
        assert x.tobytes() == y.tobytes()


def test_the_safety_cases_are_exercised() -> None:
    """The random batches above reach every branch: near and far vehicles, accepted and refused
    segments (counted here on the same generator)."""
    rng = np.random.default_rng(17)
    numpy_test, compiled_test = _checkers(True)
    near = far = 0
    oks = []
    for _ in range(60):
        p0, v0, a0, p1, v1 = _legs(rng, 12)
        p0[:, 2] = np.abs(p0[:, 2]) + 2.0
        co, T, _ = fit_segments(p0, v0, np.zeros_like(a0), p1, v1, LIM, 0.8)
        others = [_timeline(rng, 4, float(rng.uniform(-10.0, 10.0)), far) for far in (False, True)]
        t0 = np.full(12, 5.0)
        pts = co[:, :, 0]  # the segments' start points: a coarse sample for counting
        for tl in others:
            box = tl.box_between(5.0, 5.0 + float(T.max()))
            assert box is not None
            gap = np.maximum(0.0, np.maximum(box[0] - pts.max(axis=0), pts.min(axis=0) - box[1]))
            if float(np.linalg.norm(gap)) > PARAMS.safety.planned_separation_m + 3.0:
                far += 1
            else:
                near += 1
        ok, _, _ = compiled_test.check(co, T, t0, others, [])
        ok_ref, _, _ = numpy_test.check(co, T, t0, others, [])
        assert np.array_equal(ok, ok_ref)
        oks.append(ok)
    every = np.concatenate(oks)
    assert near > 0 and far > 0
    assert every.any() and not every.all()


def test_a_kernel_that_cannot_be_cached_is_compiled_without_the_cache(
        caplog: pytest.LogCaptureFixture, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(jit_module, "_warned", False)  # the process's first such kernel
    source = "def double(x):\n    return 2.0 * x\n"
    space: dict[str, Any] = {}
    exec(compile(source, "<no file>", "exec"), space)  # numba finds no file to cache beside
    with caplog.at_level(logging.WARNING, logger="planner.search.jit"):
        kernel = njit(space["double"])
    assert kernel(3.0) == 6.0
    assert "not cached" in caplog.text


def test_the_warmup_thread_ends_with_close_and_hands_over_its_error(
        monkeypatch: pytest.MonkeyPatch) -> None:
    from planner.search import kernel_warmup

    warm = kernel_warmup.KernelWarmup(LIM)
    warm.close()
    assert not warm._thread.is_alive()

    def broken(limits: object) -> None:
        raise ValueError("no kernel")

    monkeypatch.setattr(kernel_warmup, "warm_kernels", broken)
    failed = kernel_warmup.KernelWarmup(LIM)
    with pytest.raises(ValueError, match="no kernel"):
        failed.close()
    assert not failed._thread.is_alive()
    failed.close()  # raised once


#: every compiled entry point: module, dispatcher name
KERNELS = [("planner.search.compiled_fit", "_fit_rows"),
           ("planner.search.compiled_safety", "_sample_points"),
           ("planner.search.compiled_safety", "_sampled_bounds"),
           ("planner.scene.compiled_clearance", "_trilinear"),
           ("planner.scene.compiled_field", "_mark"),
           ("planner.scene.compiled_field", "_signed"),
           ("planner.recon.compiled_pairs", "_pair_inputs"),
           ("planner.recon.compiled_pairs", "_pair_products"),
           ("planner.recon.compiled_fov", "_fov_one"),
           ("planner.recon.compiled_fov", "_fov_all32"),
           ("planner.recon.compiled_commit", "_store")]


@pytest.mark.parametrize("warm", ["planner.mission.replan:warm_imports",
                                  "daemon.service.planning:warm_up"])
def test_a_fresh_process_warmed_ahead_has_every_kernel_loaded(warm: str) -> None:
    """The re-planner's and the daemon's planning worker's warm-ups load every compiled kernel
    (numba's first-call cost off the first re-plan / plan); before them none is loaded."""
    import json
    import os
    import subprocess
    import sys

    module, func = warm.split(":")
    code = (
        "import importlib, json\n"
        f"kernels = {KERNELS!r}\n"
        "def loaded():\n"
        "    return [len(getattr(importlib.import_module(m), k).signatures) for m, k in kernels]\n"
        "before = loaded()\n"
        f"getattr(importlib.import_module({module!r}), {func!r})()\n"
        "print(json.dumps([before, loaded()]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=os.environ.copy()).stdout
    before, after = json.loads(out.strip().splitlines()[-1])
    assert before == [0] * len(KERNELS)
    assert all(n >= 1 for n in after)


def test_the_recon_kernels_keep_one_specialisation_as_the_planner_calls_them() -> None:
    """After the warm-up, the camera's and the pair terms' kernels called as the planner calls
    them (the cached read-only camera basis, int32 slot counts, float32 view sets) compile no
    second specialisation (another one would be compiled during a plan on a cold cache)."""
    import json
    import os
    import subprocess
    import sys

    code = (
        "import json\n"
        "import numpy as np\n"
        "from planner.params import ReconParams, VehicleLimits\n"
        "from planner.recon import Camera\n"
        "from planner.recon.pair_weights import pair_weights\n"
        "import planner.recon.compiled_fov as cf, planner.recon.compiled_pairs as cp\n"
        "from planner.search.kernel_warmup import warm_kernels\n"
        "warm_kernels(VehicleLimits())\n"
        "cam = Camera()\n"
        "off = np.ones((5, 3), dtype=np.float32)\n"
        "cam.in_fov(np.zeros(3), 0.2, -0.3, off.astype(np.float64))\n"
        "cam.in_fov_offsets_all(off)\n"
        "store = np.ones((4, 3, 3), dtype=np.float32), np.ones((4, 3), dtype=np.float32)\n"
        "pair_weights(store[0], store[1], store[1].copy(), np.arange(2), off[:2], off[:2, 0],\n"
        "             off[:2, 1], np.array([1, 2], dtype=np.int32), ReconParams(), 40.0)\n"
        "ks = [cf._fov_one, cf._fov_all32, cp._pair_inputs, cp._pair_products]\n"
        "print(json.dumps([len(k.signatures) for k in ks]))\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, env=os.environ.copy()).stdout
    assert json.loads(out.strip().splitlines()[-1]) == [1, 1, 1, 1]
