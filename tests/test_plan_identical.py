"""Speed levers that leave the plan identical (issue 13, part 2: planning time), each against
its simple twin:

- ``Visibility`` remembers every set it ray-cast by the exact position: a position its LRU has
  evicted is not ray-cast again, and gets the set a store-less ``Visibility`` computes;
- ``scalar_camera_basis`` (remembered) is ``camera_basis``;
- the loss map's ``fft_convolve_same`` is ``scipy.signal.fftconvolve(mode="same")``, bit for bit;
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scene_helpers import box_scene

import planner.mission.prep as mission_prep
from planner.params import PlannerParams
from planner.recon import Visibility
from planner.recon.camera import camera_basis, scalar_camera_basis


def _scene() -> Any:
    return box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),))


def test_an_evicted_set_comes_back_identical_without_a_new_ray_cast() -> None:
    prep = mission_prep.prepare(_scene(), PlannerParams())
    rng = np.random.default_rng(5)
    lattice = prep.candidates[rng.choice(len(prep.candidates), 12, replace=False)]
    off = lattice[:6] + rng.normal(0.0, 0.7, (6, 3))  # off the lattice (refit, mid-segment)
    small = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3)
    plain = Visibility(prep.scene.mesh, prep.samples, prep.camera, cache_size=3,
                       store_max_indices=0)
    for vis in (small, plain):
        assert vis.prefetch(lattice) == 12
        for p in off:
            vis.view_set(p)
    # everything was evicted from the 3-entry LRU: only the store-less one ray-casts again
    assert small.prefetch(lattice) == 0
    assert plain.prefetch(lattice) == 12
    for p in [*lattice, *off]:
        a, b = small.view_set(p), plain.view_set(p)
        assert np.array_equal(a.indices, b.indices)
        assert np.array_equal(a.offsets, b.offsets)
        assert np.array_equal(a.dist_m, b.dist_m)
        assert np.array_equal(a.cos_incidence, b.cos_incidence)
    assert sum(small.view_set(p).size for p in off) > 0


def test_the_remembered_camera_basis_is_the_computed_one() -> None:
    rng = np.random.default_rng(3)
    for yaw, pitch in rng.uniform(-3.5, 3.5, (20, 2)):
        for _ in range(2):  # computed, then remembered
            for a, b in zip(scalar_camera_basis(float(yaw), float(pitch)),
                            camera_basis(float(yaw), float(pitch)), strict=True):
                assert np.array_equal(a, b)
                assert not a.flags.writeable


def test_the_loss_map_convolution_is_scipys_bit_for_bit() -> None:
    from scipy.signal import fftconvolve

    from planner.recon.fft_same import fft_convolve_same

    rng = np.random.default_rng(8)
    for shape_a, shape_b in (((97, 131), (41, 41)), ((50, 23), (7, 9)), ((8, 300), (31, 31)),
                             ((40, 40), (1, 1))):
        a = rng.exponential(1.0, shape_a) * (rng.random(shape_a) < 0.3)
        b = (rng.random(shape_b) < 0.7).astype(np.float64)
        assert np.array_equal(fft_convolve_same(a, b), fftconvolve(a, b, mode="same"))
