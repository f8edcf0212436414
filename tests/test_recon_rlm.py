"""Reconstructability loss map (eq. 9) and task localisation."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from recon_helpers import Samples

from planner.params import ReconParams, RlmParams
from planner.recon import (
    LossMap,
    loss_map,
    n_tasks_for,
    reference_loss_map,
    reference_select_tasks,
    select_tasks,
)

RP = ReconParams()
LP = RlmParams()
DMAX = 20.0  # r1 = 15 m


def _plane_samples(nx: int, ny: int, spacing: float, seed: int = 0) -> Samples:
    rng = np.random.default_rng(seed)
    xs, ys = np.meshgrid(np.arange(nx) * spacing, np.arange(ny) * spacing, indexing="ij")
    pts = np.stack([xs.ravel(), ys.ravel(), rng.uniform(0, 10, xs.size)], axis=1)
    pts[:, :2] += rng.uniform(-0.4, 0.4, (len(pts), 2)) * spacing
    nrm = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    return Samples(pts, nrm, np.zeros(len(pts), np.int64), np.zeros(len(pts), bool))


def test_fast_equals_reference() -> None:
    smp = _plane_samples(60, 40, 1.5)
    rng = np.random.default_rng(3)
    hp = rng.uniform(0, RP.h_max, len(smp.points))
    fast = loss_map(smp, hp, LP, RP, DMAX)
    ref = reference_loss_map(smp, hp, LP, RP, DMAX)
    assert fast.shape == ref.shape == (18, 12)  # ceil(88.5 / 5), ceil(58.5 / 5) (jittered)
    assert np.allclose(fast.origin_xy, ref.origin_xy)
    # binning moves points by <= 0.32 m: only the ring around r1 can differ
    assert np.max(np.abs(fast.values - ref.values)) <= 0.03 * ref.values.max()
    assert fast.values.sum() == pytest.approx(ref.values.sum(), rel=0.01)


def test_loss_where_coverage_is_missing() -> None:
    smp = _plane_samples(80, 30, 1.5, seed=1)
    x = smp.points[:, 0]
    hp = np.where(x < 60, RP.h_max, 0.0)  # west half covered, east half not
    lm = loss_map(smp, hp, LP, RP, DMAX)
    centres = lm.cell_centres()
    west = centres[..., 0] < 60 - lm.r1_m
    east = centres[..., 0] > 60
    assert np.all(lm.values[west] == 0.0)
    assert np.all(lm.values[east] > 0.0)
    tasks, losses = select_tasks(lm, 7, DMAX)
    assert len(tasks) >= 2
    assert np.all(tasks[:, 0] > 60 - lm.r1_m)
    assert np.all(np.diff(losses) <= 0)
    assert lm.value_at(tasks) == pytest.approx(losses)


def test_task_spacing_and_count() -> None:
    smp = _plane_samples(120, 120, 1.5, seed=2)
    rng = np.random.default_rng(4)
    hp = rng.uniform(0, RP.h_max, len(smp.points))
    lm = loss_map(smp, hp, LP, RP, DMAX)
    for n, spacing in ((7, DMAX), (12, DMAX), (50, 30.0)):
        tasks, losses = select_tasks(lm, n, spacing)
        assert 1 <= len(tasks) <= n
        d = np.linalg.norm(tasks[:, None] - tasks[None, :], axis=2)
        np.fill_diagonal(d, np.inf)
        assert d.min() > spacing
        # greedy: the first task is the global maximum
        assert losses[0] == lm.values.max()
    # an all-covered scene has no tasks
    lm0 = loss_map(smp, np.full(len(smp.points), RP.h_max), LP, RP, DMAX)
    assert select_tasks(lm0, 7, DMAX)[0].shape == (0, 2)


def test_extent_and_errors() -> None:
    smp = _plane_samples(10, 10, 2.0)
    hp = np.zeros(len(smp.points))
    lm = loss_map(smp, hp, LP, RP, DMAX, extent_xy=[[-50, -50], [50, 50]])
    assert lm.shape == (20, 20)
    assert lm.extent_xy() == (-50.0, 50.0, -50.0, 50.0)
    with pytest.raises(ValueError, match="h_prime"):
        loss_map(smp, hp[:-1], LP, RP, DMAX)


@dataclass
class _FakeScene:
    footprint_area_m2: float


def test_n_tasks_rule() -> None:
    assert n_tasks_for(_FakeScene(300 * 250), LP) == 12
    assert n_tasks_for(_FakeScene(100 * 80), LP) == 7


def test_n_tasks_accepts_planner_params() -> None:
    from planner.params import PlannerParams

    assert n_tasks_for(_FakeScene(40_000), PlannerParams()) == 12


@settings(max_examples=150, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(1, 30), st.integers(1, 30), st.integers(0, 15),
       st.sampled_from([0.0, 4.9, 5.0, 7.1, 20.0, 200.0]), st.sampled_from([0.0, 0.3, 0.8]))
def test_select_tasks_is_its_one_by_one_twin(seed: int, nx: int, ny: int, n: int,
                                             spacing: float, zeros: float) -> None:
    """The marked-once form against the candidate-by-candidate loop: the same tasks, bit for
    bit, with ties of loss, cells without loss and spacings on the cell pitch (5 m)."""
    rng = np.random.default_rng(seed)
    vals = rng.choice([1.0, 2.0, 3.5], size=(nx, ny)) if seed % 3 == 0 else rng.random((nx, ny))
    vals[rng.random((nx, ny)) < zeros] = 0.0
    lm = LossMap(rng.normal(size=2) * 100.0, 5.0, 15.0, vals)
    a, b = select_tasks(lm, n, spacing), reference_select_tasks(lm, n, spacing)
    assert a[0].tobytes() == b[0].tobytes() and a[1].tobytes() == b[1].tobytes()
