"""The camera's compiled image-rectangle tests (planner.recon.compiled_fov, used by
``Camera.in_fov`` and ``Camera.in_fov_offsets_all``) against the numpy forms
(``reference_in_fov``, ``reference_in_fov_offsets_all``), byte for byte: random cameras,
positions, directions and points, points on the image edges and behind the camera, empty sets,
float32 offsets (the view sets') and float64 offsets (which keep the numpy form)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.params import CameraParams
from planner.recon import Camera, scalar_camera_basis


def _camera(rng: np.random.Generator) -> Camera:
    return Camera(CameraParams(hfov_deg=float(rng.uniform(20, 120)),
                               vfov_deg=float(rng.uniform(15, 90))))


def _points(rng: np.random.Generator, cam: Camera, pos: np.ndarray, yaw: float, pitch: float,
            n: int) -> np.ndarray:
    """Random points around pos, a third of them on the image's edges (a z tan_half)."""
    pts = pos + rng.normal(size=(n, 3)) * rng.choice([1.0, 30.0])
    fwd, right, up = scalar_camera_basis(yaw, pitch)
    k = n // 3
    z = rng.uniform(-5, 40, size=k)
    side = rng.choice([-1.0, 1.0], size=(k, 2))
    pts[:k] = (pos + z[:, None] * fwd + (side[:, 0] * z * cam.tan_half_h)[:, None] * right
               + (side[:, 1] * z * cam.tan_half_v * rng.uniform(0, 1, k))[:, None] * up)
    return pts


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 300))
def test_in_fov_is_the_numpy_form_bit_for_bit(seed: int, n: int) -> None:
    rng = np.random.default_rng(seed)
    cam = _camera(rng)
    pos = rng.normal(size=3) * 50
    yaw, pitch = float(rng.uniform(-4, 4)), float(rng.uniform(-1.6, 0.3))
    pts = _points(rng, cam, pos, yaw, pitch, n)
    got = cam.in_fov(pos, yaw, pitch, pts)
    ref = cam.reference_in_fov(pos, yaw, pitch, pts)
    assert got.dtype == ref.dtype and got.shape == ref.shape
    assert got.tobytes() == ref.tobytes()


@settings(max_examples=200, deadline=None)
@given(st.integers(0, 2**32 - 1), st.integers(0, 300), st.sampled_from([np.float32, np.float64]))
def test_in_fov_offsets_all_is_the_numpy_form_bit_for_bit(seed: int, n: int,
                                                         dtype: type) -> None:
    rng = np.random.default_rng(seed)
    cam = _camera(rng)
    yaw_k, pitch_k = cam.directions()
    k = int(rng.integers(0, yaw_k.size))
    pos = np.zeros(3)
    off = _points(rng, cam, pos, float(yaw_k[k]), float(pitch_k[k]), n).astype(dtype)
    got = cam.in_fov_offsets_all(off)
    ref = cam.reference_in_fov_offsets_all(off)
    assert got.dtype == ref.dtype and got.shape == ref.shape == (cam.n_directions, n)
    assert got.tobytes() == ref.tobytes()
    if n >= 30:
        assert got.any() and not got.all()
