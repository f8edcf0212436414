"""Task allocation: codec (paper Tables 1-2), fitness terms (eq. 10), seeded PSO, logging trap."""

from __future__ import annotations

import logging
import math
import os
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import planner.alloc.allocation as alloc
from planner.alloc import allocate, decode, encode, fitness, fitness_terms
from planner.params import AllocationParams

PAPER_X = [1.56, 2.80, 1.23, 2.02, 1.79, 3.20, 2.91, 3.11]


def test_paper_table_1_2_decoding() -> None:
    # Paper 3.2: the integer part picks the UAV, ascending codes give the order.
    # UAV1: T3 (1.23), T1 (1.56), T5 (1.79); UAV2: T4 (2.02), T2 (2.80), T7 (2.91);
    # UAV3: T8 (3.11), T6 (3.20). (1-based task numbers as in the paper.)
    seqs = decode(PAPER_X, 3)
    assert [[t + 1 for t in s] for s in seqs] == [[3, 1, 5], [4, 2, 7], [8, 6]]


@settings(max_examples=60, deadline=None)
@given(n_uav=st.integers(1, 9), n_t=st.integers(1, 14), data=st.data())
def test_codec_round_trip(n_uav: int, n_t: int, data: st.DataObject) -> None:
    owner = data.draw(st.lists(st.integers(0, n_uav - 1), min_size=n_t, max_size=n_t))
    perm = data.draw(st.permutations(list(range(n_t))))
    seqs: list[list[int]] = [[] for _ in range(n_uav)]
    for t in perm:
        seqs[owner[t]].append(t)
    x = encode(seqs, n_t)
    assert np.all((x > 1) & (x < n_uav + 1))
    assert decode(x, n_uav) == seqs


def test_decode_edges_and_encode_errors() -> None:
    # values at/over the box edges go to the first/last vehicle; ties keep task order
    assert decode([1.0, 4.0, 3.999, 2.5, 2.5], 3) == [[0], [3, 4], [2, 1]]
    with pytest.raises(ValueError, match="exactly once"):
        encode([[0, 1], [1]], 3)
    with pytest.raises(ValueError, match="finite"):
        decode([1.5, math.nan], 2)


def test_fitness_terms_hand_made() -> None:
    tasks = np.array([[10.0, 0, 0], [10, 10, 0], [0, 10, 0]])
    starts = np.array([[0.0, 0, 0], [0, 0, 5]])
    dirs = np.array([[1.0, 0, 0], [0, 0, 0]])
    d_ref = 20.0
    # UAV1 takes all three: legs 10, 10, 10; turns 0 at start, 90 deg at T1 and at T2
    x = encode([[0, 1, 2], []], 3)
    b, a, d = (float(v[0]) for v in fitness_terms(x, tasks, starts, dirs, d_ref))
    assert b == pytest.approx(0.5)
    assert a == pytest.approx(10.0 / d_ref)
    assert d == pytest.approx(30.0 / d_ref)  # the idle vehicle's length is 0
    # UAV1 takes T2 first: start turn 45 deg, then 135 deg turn at T2 towards T1
    x = encode([[1, 0], [2]], 3)
    b, a, d = (float(v[0]) for v in fitness_terms(x, tasks, starts, dirs, d_ref))
    leg0, leg1, leg2 = math.hypot(10, 10), 10.0, math.hypot(10, 5)
    assert b == pytest.approx(0.75)
    assert a == pytest.approx((leg0 + leg1 + leg2) / 3 / d_ref)
    assert d == pytest.approx((leg0 + leg1 - leg2) / d_ref)
    # a vehicle at rest (zero direction) makes no start turn
    x = encode([[0, 1], [2]], 3)
    b2 = float(fitness_terms(x, tasks, starts, dirs, d_ref)[0][0])
    assert b2 == pytest.approx(0.5)  # UAV1's 90 deg at T1; UAV2 (at rest) turns nothing
    p = AllocationParams()
    f = fitness(x, tasks, starts, dirs, p, d_ref)
    bb, aa, dd = fitness_terms(x, tasks, starts, dirs, d_ref)
    assert f[0] == pytest.approx(p.k4 * bb[0] + p.k5 * aa[0] + p.k6 * dd[0])


def test_fitness_is_vectorised_over_particles() -> None:
    rng = np.random.default_rng(0)
    tasks = rng.uniform(0, 100, (7, 3))
    starts = rng.uniform(0, 100, (3, 3))
    dirs = rng.normal(size=(3, 3))
    X = rng.uniform(1, 4, (16, 7))
    batch = fitness(X, tasks, starts, dirs)
    one = np.array([fitness(x[None], tasks, starts, dirs)[0] for x in X])
    assert np.allclose(batch, one)


@settings(max_examples=150, deadline=None)
@given(n_t=st.integers(1, 14), n_uav=st.integers(1, 5), n_p=st.integers(1, 45),
       seed=st.integers(0, 2**32 - 1), repeat=st.booleans(), rest=st.booleans(),
       coarse=st.booleans())
def test_swarm_fitness_equals_the_reference_bit_for_bit(
        n_t: int, n_uav: int, n_p: int, seed: int, repeat: bool, rest: bool,
        coarse: bool) -> None:
    # the table form the PSO evaluates (SwarmFitness) against fitness (the reference), with
    # repeated points (zero-length legs), vehicles at rest (no start turn) and tied codes
    rng = np.random.default_rng(seed)
    tasks = rng.uniform(-150, 150, (n_t, 3))
    starts = rng.uniform(-150, 150, (n_uav, 3))
    if repeat:
        tasks[-1] = tasks[0]
        starts[0] = tasks[0]
    dirs = rng.normal(size=(n_uav, 3))
    if rest:
        dirs[0] = 0.0
    X = rng.uniform(1 + 1e-6, n_uav + 1 - 1e-6, (n_p, n_t))
    if coarse:
        X = np.round(X, 1)
    p = AllocationParams()
    d_ref = alloc._default_d_ref(tasks, starts)
    want = fitness(X, tasks, starts, dirs, p, d_ref)
    got = alloc.SwarmFitness(tasks, starts, dirs, p, d_ref)(X)
    assert np.array_equal(got, want)


def test_swarm_fitness_beyond_its_table_size_is_the_reference() -> None:
    rng = np.random.default_rng(3)
    tasks = rng.uniform(0, 100, (alloc.MAX_TABLE_POINTS, 3))
    starts, dirs = rng.uniform(0, 100, (2, 3)), rng.normal(size=(2, 3))
    X = rng.uniform(1, 3, (5, len(tasks)))
    sf = alloc.SwarmFitness(tasks, starts, dirs, AllocationParams(), 150.0)
    assert not sf.tables
    assert np.array_equal(sf(X), fitness(X, tasks, starts, dirs, AllocationParams(), 150.0))


def _clusters() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    rng = np.random.default_rng(4)
    centres = np.array([[0.0, 0, 30], [200, 0, 30], [100, 180, 30]])
    tasks = np.vstack([c + rng.normal(0, 8, (4, 3)) * [1, 1, 0] for c in centres])
    starts = centres - [0, 0, 20]
    return tasks, starts, np.zeros((3, 3))


def test_allocation_is_sensible_and_seeded(tmp_path: Path, monkeypatch: pytest.MonkeyPatch
                                           ) -> None:
    monkeypatch.chdir(tmp_path)
    root = logging.getLogger()
    handlers, level = list(root.handlers), root.level
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    tasks, starts, dirs = _clusters()
    seqs = allocate(tasks, starts, dirs, AllocationParams(), seed=7)
    # each vehicle serves the cluster it starts in
    assert [sorted(s) for s in seqs] == [[0, 1, 2, 3], [4, 5, 6, 7], [8, 9, 10, 11]]
    assert allocate(tasks, starts, dirs, AllocationParams(), seed=7) == seqs
    # the caller's RNG stream is untouched, logging is untouched, no report.log anywhere here
    assert np.array_equal(np.random.get_state()[1], before)
    assert root.handlers == handlers and root.level == level
    assert not (tmp_path / "report.log").exists()
    cfg = Path(os.environ["LOG_CFG"])
    assert "incremental: true" in cfg.read_text() and "version: 1" in cfg.read_text()
    assert cfg.parent != tmp_path


def test_allocation_degenerate_inputs() -> None:
    starts = np.array([[0.0, 0, 10], [50, 0, 10], [100, 0, 10]])
    assert allocate(np.zeros((0, 3)), starts, np.zeros((3, 3))) == [[], [], []]
    two = allocate(np.array([[0.0, 5, 20], [100, 5, 20]]), starts, np.zeros((3, 3)), seed=1)
    assert sorted(t for s in two for t in s) == [0, 1]
    with pytest.raises(ValueError, match="start_dirs"):
        allocate(np.zeros((2, 3)), starts, np.zeros((2, 3)))
