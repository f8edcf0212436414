"""The camera model: field of view, maximum observation distance and the discrete direction set.

A view is a position ``pos_enu`` (metres, plan ENU) plus a heading ``yaw_rad`` (clockwise from
north) and a gimbal pitch ``pitch_rad`` (negative down, 0 = horizontal, -pi/2 = nadir). There is
no roll: the image's horizontal axis stays horizontal (the gimbal levels it), so the camera basis
is

- forward ``f`` = ``frames.enu_direction_from_yaw_pitch(yaw, pitch)``;
- right ``r`` = the horizontal unit vector at heading ``yaw + 90 deg``;
- up ``u`` = ``r x f`` (points to the top of the image).

A point ``p`` is inside the image rectangle when, with ``d = p - pos``, ``d.f > 0``,
``|d.r| <= (d.f) tan(hfov/2)`` and ``|d.u| <= (d.f) tan(vfov/2)``. The horizontal field of view
(73.7 deg by default) lies along ``r``.

``d_max`` (paper eq. 4) comes from the target ground sampling distance
(``CameraParams.d_max_m``: ``gsd * focal / pixel_pitch``, 43.8 m at 1.2 cm/px on the Phantom 4
RTK camera) unless ``d_max_override_m`` is set.

The discrete direction set used by the contribution query is every yaw of
``n_yaw`` equally spaced headings (0, 360/n_yaw, ... degrees) crossed with every pitch of
``pitch_set_deg``; nadir views are kept once per yaw because the image rectangle turns with yaw.
"""

from __future__ import annotations

import functools
import math

import numpy as np
from numpy.typing import ArrayLike

from planner.arrays import BoolArray, FloatArray, FloatingArray
from planner.frames import enu_direction_from_yaw_pitch
from planner.params import CameraParams


def _points(points: ArrayLike, name: str = "points") -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ValueError(f"{name}: expected (n, 3) array, got shape {arr.shape}")
    return arr


def _position(pos: ArrayLike, name: str = "pos_enu") -> FloatArray:
    arr = np.asarray(pos, dtype=np.float64)
    if arr.shape != (3,):
        raise ValueError(f"{name}: expected (3,) array, got shape {arr.shape}")
    return arr


def camera_basis(yaw_rad: ArrayLike, pitch_rad: ArrayLike) -> tuple[FloatArray, ...]:
    """Forward, right and up unit vectors (each (..., 3), ENU) for headings and pitches."""
    yaw = np.asarray(yaw_rad, dtype=np.float64)
    pitch = np.asarray(pitch_rad, dtype=np.float64)
    fwd = enu_direction_from_yaw_pitch(yaw, pitch)
    right = enu_direction_from_yaw_pitch(yaw + math.pi / 2, np.zeros_like(pitch))
    up = np.cross(right, fwd)
    return fwd, right, up


@functools.lru_cache(maxsize=4096)
def scalar_camera_basis(yaw_rad: float, pitch_rad: float) -> tuple[FloatArray, ...]:
    """``camera_basis`` of one (yaw, pitch), remembered (the same arrays, read-only): a plan asks
    for the few headings of its yaw rows and pitch set thousands of times."""
    # ``camera_basis`` written out for one direction: the same numpy sin / cos of the same
    # float64 values, and np.cross's products and differences in float64 (no fused operation
    # either way), so the same bits at a tenth of the cost (tested against camera_basis)
    y, p = np.float64(yaw_rad), np.float64(pitch_rad)
    cp = float(np.cos(p))
    f0, f1, f2 = cp * float(np.sin(y)), cp * float(np.cos(y)), float(np.sin(p))
    yr = y + math.pi / 2
    c0 = float(np.cos(np.float64(0.0)))
    r0, r1, r2 = c0 * float(np.sin(yr)), c0 * float(np.cos(yr)), float(np.sin(np.float64(0.0)))
    out = (np.array([f0, f1, f2]), np.array([r0, r1, r2]),
           np.array([r1 * f2 - r2 * f1, r2 * f0 - r0 * f2, r0 * f1 - r1 * f0]))
    for v in out:
        v.setflags(write=False)
    return out


class Camera:
    """Pinhole camera with a levelled gimbal. See the module docstring for the conventions."""

    def __init__(self, params: CameraParams | None = None) -> None:
        self.params = params if params is not None else CameraParams()
        self.d_max_m: float = float(self.params.d_max_m)
        self.hfov_rad: float = math.radians(self.params.hfov_deg)
        self.vfov_rad: float = math.radians(self.params.vfov_deg)
        self.tan_half_h: float = math.tan(self.hfov_rad / 2)
        self.tan_half_v: float = math.tan(self.vfov_rad / 2)
        self.pitch_min_rad: float = math.radians(self.params.gimbal_pitch_min_deg)
        self.pitch_max_rad: float = math.radians(self.params.gimbal_pitch_max_deg)
        self.cos_max_incidence: float = math.cos(math.radians(self.params.max_incidence_deg))
        n_yaw = self.params.n_yaw
        yaws = np.arange(n_yaw, dtype=np.float64) * (2 * math.pi / n_yaw)
        pitches = np.radians(np.asarray(self.params.pitch_set_deg, dtype=np.float64))
        self._sin_yaw, self._cos_yaw = np.sin(yaws), np.cos(yaws)
        self._sin_pitch, self._cos_pitch = np.sin(pitches), np.cos(pitches)
        yy, pp = np.meshgrid(yaws, pitches, indexing="ij")
        self._yaw = yy.ravel()
        self._pitch = pp.ravel()
        self._yaw.setflags(write=False)
        self._pitch.setflags(write=False)
        fwd, right, up = camera_basis(self._yaw, self._pitch)
        # (k, 3, 3): rows forward, right, up of each direction of the set.
        self._basis = np.stack([fwd, right, up], axis=1)

    @property
    def n_directions(self) -> int:
        return int(self._yaw.size)

    def directions(self) -> tuple[FloatArray, FloatArray]:
        """The discrete direction set: ``(yaw_rad (k,), pitch_rad (k,))``, yaw-major order."""
        return self._yaw, self._pitch

    def clamp_pitch(self, pitch_rad: float) -> float:
        """Pitch limited to the gimbal range."""
        return float(min(max(pitch_rad, self.pitch_min_rad), self.pitch_max_rad))

    def in_fov(
        self, pos: ArrayLike, yaw_rad: float, pitch_rad: float, points: ArrayLike
    ) -> BoolArray:
        """Which points lie inside the image rectangle (any distance).

        pos: (3,) metres ENU; yaw_rad clockwise from north; pitch_rad negative down;
        points: (n, 3) metres ENU. Returns (n,) bool. Compiled (planner.recon.compiled_fov:
        the same bits as ``reference_in_fov``)."""
        from planner.recon.compiled_fov import fov_one

        p = _position(pos)
        pts = _points(points)
        fwd, right, up = scalar_camera_basis(float(yaw_rad), float(pitch_rad))
        return fov_one(pts, p, fwd, right, up, self.tan_half_h, self.tan_half_v)

    def reference_in_fov(
        self, pos: ArrayLike, yaw_rad: float, pitch_rad: float, points: ArrayLike
    ) -> BoolArray:
        """``in_fov`` in numpy: which points lie inside the image rectangle (any distance).

        pos: (3,) metres ENU; yaw_rad clockwise from north; pitch_rad negative down;
        points: (n, 3) metres ENU. Returns (n,) bool.
        """
        p = _position(pos)
        pts = _points(points)
        fwd, right, up = scalar_camera_basis(float(yaw_rad), float(pitch_rad))
        d = pts - p

        def dot(v: FloatArray) -> FloatArray:  # element-wise, no BLAS (see in_fov_offsets_all)
            return np.asarray(d[:, 0] * v[0] + d[:, 1] * v[1] + d[:, 2] * v[2])

        return bool_fov(dot(fwd), dot(right), dot(up), self.tan_half_h, self.tan_half_v)

    def in_fov_all(self, pos: ArrayLike, points: ArrayLike) -> BoolArray:
        """``in_fov`` for every direction of the set at once: (k, n) bool."""
        p = _position(pos)
        pts = _points(points)
        return self.in_fov_offsets_all(pts - p)

    def in_fov_offsets_all(self, offsets: FloatingArray) -> BoolArray:
        """As ``in_fov_all`` from precomputed offsets ``points - pos`` ((n, 3), any float).
        float32 offsets (the view sets') are tested compiled (planner.recon.compiled_fov: the
        same bits as ``reference_in_fov_offsets_all``), others in numpy."""
        if offsets.dtype != np.float32:
            return self.reference_in_fov_offsets_all(offsets)
        from planner.recon.compiled_fov import fov_all32

        return fov_all32(offsets, self._sin_yaw, self._cos_yaw, self._sin_pitch,
                         self._cos_pitch, self.tan_half_h, self.tan_half_v)

    def reference_in_fov_offsets_all(self, offsets: FloatingArray) -> BoolArray:
        """``in_fov_offsets_all`` in numpy, from offsets ``points - pos`` ((n, 3), any float).

        Uses the yaw x pitch structure of the set (element-wise numpy, no BLAS call: BLAS
        threads stall on a loaded 2-core machine): with ``hf = d . (sin yaw, cos yaw, 0)``,
        forward ``z = cos p hf + sin p d_z``, right ``x = cos yaw d_x - sin yaw d_y`` and up
        ``y = -sin p hf + cos p d_z``.
        """
        dt = offsets.dtype if offsets.dtype == np.float32 else np.float64
        ox, oy, oz = (offsets[:, i].astype(dt, copy=False) for i in range(3))
        sy, cy = self._sin_yaw.astype(dt)[:, None], self._cos_yaw.astype(dt)[:, None]
        sp = self._sin_pitch.astype(dt)[:, None, None]
        cp = self._cos_pitch.astype(dt)[:, None, None]
        hf = (sy * ox + cy * oy)[None, :, :]  # (1, n_yaw, n)
        x = (cy * ox - sy * oy)[None, :, :]
        z = cp * hf + sp * oz  # (n_pitch, n_yaw, n)
        y = cp * oz - sp * hf
        ok = bool_fov(z, x, y, self.tan_half_h, self.tan_half_v)
        # direction k = i_yaw * n_pitch + i_pitch (yaw-major, as directions())
        return ok.transpose(1, 0, 2).reshape(self.n_directions, -1)


def bool_fov(
    z: FloatingArray,
    x: FloatingArray,
    y: FloatingArray,
    tan_half_h: float,
    tan_half_v: float,
) -> BoolArray:
    """Image-rectangle test in camera coordinates (z forward, x right, y up); any shapes."""
    return (z > 0) & (np.abs(x) <= z * tan_half_h) & (np.abs(y) <= z * tan_half_v)
