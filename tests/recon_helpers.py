"""Small scenes for the planner-recon tests, built from trimesh boxes (independent of A1's code)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np
import trimesh
from numpy.typing import NDArray


@dataclass
class Samples:
    """Same fields as planner.scene.sampling.SurfaceSamples."""

    points: NDArray[np.float64]
    normals: NDArray[np.float64]
    face_index: NDArray[np.int64]
    is_ground: NDArray[np.bool_]


def ground(size_x: float, size_y: float, z: float = 0.0) -> trimesh.Trimesh:
    """A two-triangle ground rectangle [0, size_x] x [0, size_y] at height z, normal up."""
    v = np.array([[0, 0, z], [size_x, 0, z], [size_x, size_y, z], [0, size_y, z]], float)
    f = np.array([[0, 1, 2], [0, 2, 3]])
    return trimesh.Trimesh(v, f, process=False)


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]) -> trimesh.Trimesh:
    lo_a, hi_a = np.asarray(lo, float), np.asarray(hi, float)
    m = trimesh.creation.box(extents=hi_a - lo_a)
    m.apply_translation((lo_a + hi_a) / 2)
    return m


def scene(parts: list[trimesh.Trimesh]) -> trimesh.Trimesh:
    return trimesh.util.concatenate(parts)


def grid_samples(mesh: trimesh.Trimesh, spacing: float, seed: int = 0) -> Samples:
    """Roughly uniform samples (even-count area sampling) with face normals."""
    count = max(1, int(mesh.area / spacing**2))
    pts, fi = trimesh.sample.sample_surface_even(mesh, count, seed=seed)
    nrm = np.asarray(mesh.face_normals[fi])
    is_ground = nrm[:, 2] > 0.99
    is_ground &= pts[:, 2] < 1e-6
    return Samples(np.asarray(pts, float), nrm, np.asarray(fi, np.int64), is_ground)


def wall_scene() -> tuple[trimesh.Trimesh, Samples]:
    """A 40 x 40 m ground with a 20 m long, 10 m high, 1 m thick wall along x at y = 20."""
    mesh = scene([ground(40, 40), box((10, 20, 0), (30, 21, 10))])
    return mesh, grid_samples(mesh, 2.0)


def town_scene(n_side: int = 4, spacing: float = 30.0, seed: int = 0) -> trimesh.Trimesh:
    """n_side^2 boxes of random height on a ground plane."""
    rng = np.random.default_rng(seed)
    size = n_side * spacing + 20
    parts = [ground(size, size)]
    for i in range(n_side):
        for j in range(n_side):
            x0 = 10 + i * spacing + rng.uniform(0, 5)
            y0 = 10 + j * spacing + rng.uniform(0, 5)
            w, d = rng.uniform(10, 20, 2)
            h = rng.uniform(8, 40)
            parts.append(box((x0, y0, 0), (x0 + w, y0 + d, h)))
    return scene(parts)


#: the arrays of a ReconState compared byte for byte by ``grown_state``
STATE_ARRAYS = ("_h", "_m", "_seen", "_obs_u", "_obs_d", "_obs_cos", "_obs_view", "_acc")


def grown_state(seed: int, *query_args: float) -> tuple[bytes, list[bytes]]:
    """A ReconState on ``wall_scene`` grown by 40 random views with 6 observation slots per
    point (they fill up: the storage rule is used), each view queried (``query(pos,
    *query_args)``) before its commit, the last 30 rolled back -> (the state's arrays as bytes,
    the queries as bytes). Two forms of a kernel patched in turn must give the same."""
    from planner.params import ReconParams
    from planner.recon import Camera, ReconState, Visibility

    mesh, samples = wall_scene()
    camera = Camera()
    rng = np.random.default_rng(seed)
    views = [(np.array([rng.uniform(0, 40), rng.uniform(0, 40), rng.uniform(12, 25)]),
              float(rng.uniform(-np.pi, np.pi)), float(rng.uniform(-1.2, 0.0)))
             for _ in range(40)]
    state = ReconState(samples, camera, Visibility(mesh, samples, camera),
                       ReconParams(max_obs_per_point=6))
    queries = []
    for pos, yaw, pitch in views:
        queries.append(state.query(pos, *query_args)[0].tobytes())
        state.commit(pos, yaw, pitch)
    state.rollback(30)
    assert np.count_nonzero(state.h) > 0 and int(state.n_observations.max()) > 6
    return b"".join(getattr(state, n).tobytes() for n in STATE_ARRAYS), queries


def h_prime_from_scratch(prep: Any, caps: list[Any], rp: Any = None) -> NDArray[np.float64]:
    """h' of every sample of a prepared scene from the captures ``caps`` (pos_enu, yaw_rad,
    gimbal_pitch_rad), from scratch (eq. 5 over every pair: no storage cap); ``rp`` the
    ReconParams (default: the scene's)."""
    from planner.recon import h_prime_of, reference_h

    rp = (prep.params.recon if rp is None else rp).model_copy(
        update={"max_obs_per_point": 10**6})
    views = [(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad) for c in caps]
    vis = [prep.visibility.visible(*v) for v in views]
    h = reference_h(views, prep.samples.points, prep.samples.normals, vis, rp,
                    prep.camera.d_max_m)
    return np.asarray(h_prime_of(h, rp), dtype=np.float64)


def overlap_partners(prep: Any, caps: list[Any], min_overlap: float) -> NDArray[np.int_]:
    """For each capture, how many others share at least ``min_overlap`` of the larger one's
    visible samples (the pruning's partner rule, brute force)."""
    seen = [set(prep.visibility.visible(c.pos_enu, c.yaw_rad, c.gimbal_pitch_rad).tolist())
            for c in caps]
    n = np.zeros(len(caps), dtype=int)
    for i, a in enumerate(seen):
        for j, b in enumerate(seen):
            if i != j and a and b and len(a & b) >= min_overlap * max(len(a), len(b)):
                n[i] += 1
    return n


def random_photos(prep: Any, seed: int, n_views: int) -> list[list[Any]]:
    """``n_views`` random candidates of a prepared scene, each at its best direction, as plan
    captures split between two vehicles."""
    from planner.io import Capture

    rng = np.random.default_rng(seed)
    pos = prep.candidates[rng.choice(len(prep.candidates), n_views, replace=False)]
    caps = []
    for i, p in enumerate(pos):
        _, yaw, pitch = prep.recon.best_direction(p)
        caps.append(Capture(float(i), p.copy(), yaw, pitch))
    return [caps[: n_views // 2], caps[n_views // 2:]]


@lru_cache(maxsize=1)
def prepared_box() -> Any:
    """The pruning tests' prepared scene: one 10 x 10 x 12 m box on 22 m of ground, default
    PlannerParams (planner.mission.prep.prepare; cached: the tests only read it)."""
    from scene_helpers import box_scene

    from planner.mission import prep as mission_prep
    from planner.params import PlannerParams

    return mission_prep.prepare(box_scene(22.0, (((0.0, 0.0), (10.0, 10.0, 12.0)),)),
                                PlannerParams())


def check_narrowed_visibility(**limit: float) -> None:
    """A ``Visibility`` with a counting limit (``max_incidence_deg`` or ``max_distance_m``) on a
    small town: its fast query equals its reference twin at random positions, sees a subset of
    what the unlimited one sees, and strictly less somewhere (the limit is in force)."""
    from planner.params import CameraParams
    from planner.recon import Camera, Visibility

    mesh = town_scene(2, 30.0, seed=3)
    smp = grid_samples(mesh, 4.0, seed=1)
    cam = Camera(CameraParams())
    vis = Visibility(mesh, smp, cam, **limit)
    wide = Visibility(mesh, smp, cam)
    rng = np.random.default_rng(7)
    lo, hi = mesh.bounds
    positions = rng.uniform(np.asarray(lo) + np.array([0, 0, 3]),
                            np.array([hi[0], hi[1], hi[2] + 15]), (6, 3))
    positions = positions[~mesh.contains(positions)]
    narrowed = 0
    for pos in positions:
        fast = vis.candidates_visible(pos)
        assert np.array_equal(fast, vis.reference_visible(pos))
        assert set(fast.tolist()) <= set(wide.candidates_visible(pos).tolist())
        narrowed += len(wide.candidates_visible(pos)) - len(fast)
    assert narrowed > 0
