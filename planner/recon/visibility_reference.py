"""The reference twin of delta(s, v) (planner.recon.visibility): plain per-sample loops and a
numpy Moller-Trumbore segment/triangle test against every triangle of the mesh, obviously
correct and slow; the tests compare ``Visibility`` (grid range query, embree) with it.
"""

from __future__ import annotations

import numpy as np

from planner.arrays import FloatArray, IntArray
from planner.recon.camera import Camera

# |det| below this: the segment is parallel to the triangle's plane (no crossing)
_PARALLEL_DET = 1e-12
# a crossing this close to the segment's start (metres along it) is the start point itself
_START_EPS_M = 1e-9


def reference_visible(
    points: FloatArray,
    normals: FloatArray,
    targets: FloatArray,
    triangles: FloatArray,
    camera: Camera,
    pos_enu: FloatArray,
    yaw_rad: float | None = None,
    pitch_rad: float | None = None,
    cos_min: float | None = None,
    d_max_m: float | None = None,
) -> IntArray:
    """The sample indices (ascending, int64) of points (n, 3) with unit normals (n, 3) seen
    from pos_enu (3,): within ``d_max_m``, incidence under the camera's maximum, the
    segment to the sample's ray end point targets (n, 3) crossing none of triangles (t, 3, 3),
    and, with yaw and pitch given, inside the image. All metres, plan ENU. cos_min: cos of a
    tighter incidence limit (None: the camera's); d_max_m: a shorter range (None: the
    camera's ``d_max_m``)."""
    if cos_min is None:
        cos_min = camera.cos_max_incidence
    if d_max_m is None:
        d_max_m = camera.d_max_m
    out = []
    for i in range(points.shape[0]):
        s = points[i]
        to_cam = pos_enu - s
        dist = float(np.linalg.norm(to_cam))
        if dist > d_max_m or dist == 0.0:
            continue
        if float(np.dot(normals[i], to_cam)) / dist <= cos_min:
            continue
        if (
            yaw_rad is not None
            and pitch_rad is not None
            and not bool(camera.in_fov(pos_enu, yaw_rad, pitch_rad, s[None, :])[0])
        ):
            continue
        if segment_hits_triangles(pos_enu, targets[i], triangles):
            continue
        out.append(i)
    return np.asarray(out, dtype=np.int64)


def segment_hits_triangles(a: FloatArray, b: FloatArray, triangles: FloatArray) -> bool:
    """Moller-Trumbore: does the open segment a -> b cross any triangle of (t, 3, 3)?"""
    d = b - a
    length = float(np.linalg.norm(d))
    if length == 0.0 or len(triangles) == 0:
        return False
    d = d / length
    v0, v1, v2 = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    e1 = v1 - v0
    e2 = v2 - v0
    pvec = np.cross(d, e2)
    det = np.einsum("tj,tj->t", e1, pvec)
    ok = np.abs(det) > _PARALLEL_DET
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    tvec = a - v0
    u = np.einsum("tj,tj->t", tvec, pvec) * inv
    qvec = np.cross(tvec, e1)
    w = (qvec @ d) * inv
    t = np.einsum("tj,tj->t", e2, qvec) * inv
    hit = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > _START_EPS_M) & (t < length)
    return bool(hit.any())
