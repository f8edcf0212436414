"""What a photo images beyond the GSD limit d_max (issues 13 and 15: where the photos are taken).

The heuristic (eq. 1-8) counts only what a view sees within d_max (planner.recon.visibility),
so a photo's gain never comes from farther surfaces; but the photo still images them, and a
photogrammetry pipeline matches and triangulates whatever is in the image. A photo aimed
near the horizon (gimbal -20 deg: the top of the 53 deg image is 6.5 deg above it) at one
building images the next ones behind it at two or three times d_max, where its GSD is two or
three times the target: measured on demo building 1 (docs/benchmarks.md, "Reconstruction
quality"), 54 % of ours' photos saw that building from beyond d_max, and their points there
had twice the error of the close ones.

``ImageRange.far_share`` measures it per photo: rays through a ``grid`` of image points (cell
centres of the rectangle of ``Camera``'s field of view), first hit on the mesh (embree,
planner.recon.occlusion), and the share of the rays whose hit is farther than
``far_factor`` * d_max. Rays that hit nothing (sky) are not far: they image nothing to match.
``reference_far_share`` is the same from scratch (trimesh's ray engine, one ray at a time); the
tests compare the two.
"""

from __future__ import annotations

import numpy as np
import trimesh
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.recon.camera import Camera, _position, camera_basis
from planner.recon.occlusion import Occlusion


def image_rays(camera: Camera, yaw_rad: float, pitch_rad: float,
               grid: tuple[int, int]) -> FloatArray:
    """Unit ray directions (n_cols * n_rows, 3) ENU through the centres of a grid (n_cols
    across the image's width, n_rows down its height) of the image rectangle."""
    n_cols, n_rows = int(grid[0]), int(grid[1])
    if n_cols < 1 or n_rows < 1:
        raise ValueError(f"grid must be >= (1, 1), got {grid!r}")
    fwd, right, up = camera_basis(float(yaw_rad), float(pitch_rad))
    xs = ((np.arange(n_cols) + 0.5) / n_cols * 2.0 - 1.0) * camera.tan_half_h
    ys = ((np.arange(n_rows) + 0.5) / n_rows * 2.0 - 1.0) * camera.tan_half_v
    xx, yy = np.meshgrid(xs, ys, indexing="xy")
    d = fwd[None, :] + xx.reshape(-1, 1) * right[None, :] + yy.reshape(-1, 1) * up[None, :]
    out: FloatArray = d / np.linalg.norm(d, axis=1, keepdims=True)
    return out


class ImageRange:
    """Far share of photos over one mesh (see the module docstring).

    occlusion: the mesh's ray engine (planner.recon.occlusion.Occlusion, e.g. a Visibility's);
    camera: the camera model; grid: (columns, rows) of image rays; far_factor: a hit counts as
    far beyond far_factor * d_max.
    """

    def __init__(self, occlusion: Occlusion, camera: Camera, grid: tuple[int, int] = (12, 8),
                 far_factor: float = 1.0) -> None:
        if far_factor <= 0:
            raise ValueError(f"far_factor must be > 0, got {far_factor!r}")
        self.occ = occlusion
        self.camera = camera
        self.grid = (int(grid[0]), int(grid[1]))
        self.far_m = float(far_factor) * camera.d_max_m

    def hit_distances_m(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float) -> FloatArray:
        """(n,) distance in metres along each image ray to its first hit; inf: no hit."""
        p = _position(pos)
        dirs = image_rays(self.camera, yaw_rad, pitch_rad, self.grid)
        return self.occ.first_hit_m(np.repeat(p[None, :], len(dirs), axis=0), dirs)

    def far_share(self, pos: ArrayLike, yaw_rad: float, pitch_rad: float) -> float:
        """Share in [0, 1] of the image rays whose first hit is farther than far_factor * d_max."""
        d = self.hit_distances_m(pos, yaw_rad, pitch_rad)
        return float(np.count_nonzero(np.isfinite(d) & (d > self.far_m)) / d.size)


def reference_far_share(mesh: trimesh.Trimesh, camera: Camera, pos: ArrayLike, yaw_rad: float,
                        pitch_rad: float, grid: tuple[int, int] = (12, 8),
                        far_factor: float = 1.0) -> float:
    """``ImageRange.far_share`` from scratch: trimesh's own ray engine, one ray at a time."""
    from trimesh.ray.ray_triangle import RayMeshIntersector

    p = _position(pos)
    eng = RayMeshIntersector(mesh)
    far = 0
    dirs = image_rays(camera, yaw_rad, pitch_rad, grid)
    for d in dirs:
        loc, _, _ = eng.intersects_location(p[None, :], d[None, :], multiple_hits=True)
        if len(loc) and float(np.linalg.norm(loc - p, axis=1).min()) > far_factor * camera.d_max_m:
            far += 1
    return far / len(dirs)


__all__ = ["ImageRange", "image_rays", "reference_far_share"]
