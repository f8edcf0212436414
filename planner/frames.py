"""The one module that converts between frames.

Frames:
- plan ENU: metres east, north, up from the plan's geodetic origin (``GeoOrigin``);
- geodetic: lat, lon in degrees, alt in metres above the WGS84 ellipsoid;
- vehicle NED: metres north, east, down from a vehicle's own local origin (its GPS global origin);
- headings: ``yaw_rad`` clockwise from north (NED yaw); ENU math angles are never stored.

Nothing else in reconfleet converts coordinates; everything calls these functions.
"""

from __future__ import annotations

import math

import numpy as np
import pymap3d
from numpy.typing import ArrayLike

from planner.arrays import FloatArray
from planner.params import GeoOrigin


def _as_points(points: ArrayLike, name: str) -> FloatArray:
    arr = np.asarray(points, dtype=np.float64)
    if arr.shape[-1:] != (3,):
        raise ValueError(f"{name}: expected (..., 3) array, got shape {arr.shape}")
    return arr


def enu_to_geodetic(pos_enu: ArrayLike, origin: GeoOrigin) -> FloatArray:
    """pos_enu: (..., 3) metres ENU from origin -> (..., 3) lat_deg, lon_deg, alt_m."""
    p = _as_points(pos_enu, "pos_enu")
    lat, lon, alt = pymap3d.enu2geodetic(p[..., 0], p[..., 1], p[..., 2],
                                         origin.lat, origin.lon, origin.alt)
    return np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)], axis=-1)


def geodetic_to_enu(lla: ArrayLike, origin: GeoOrigin) -> FloatArray:
    """lla: (..., 3) lat_deg, lon_deg, alt_m -> (..., 3) metres ENU from origin."""
    g = _as_points(lla, "lla")
    e, n, u = pymap3d.geodetic2enu(g[..., 0], g[..., 1], g[..., 2],
                                   origin.lat, origin.lon, origin.alt)
    return np.stack([np.asarray(e), np.asarray(n), np.asarray(u)], axis=-1)


def enu_vector_to_ned(vec_enu: ArrayLike) -> FloatArray:
    """A free vector (velocity, acceleration) ENU -> NED. (..., 3) -> (..., 3)."""
    v = _as_points(vec_enu, "vec_enu")
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def ned_vector_to_enu(vec_ned: ArrayLike) -> FloatArray:
    """A free vector NED -> ENU. (..., 3) -> (..., 3)."""
    v = _as_points(vec_ned, "vec_ned")
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


_AFFINE_PROBE_M = 1000.0  # length of the probe vectors that measure VehicleFrame's affine map


class VehicleFrame:
    """Plan ENU <-> one vehicle's local NED, through that vehicle's GPS global origin.

    Positions go through geodetic coordinates (exact, any distance between the plan origin and
    the vehicle origin); free vectors only swap axes, since over a scene of a few km the two
    tangent planes differ by well under a milliradian.
    """

    def __init__(self, plan_origin: GeoOrigin, vehicle_origin: GeoOrigin) -> None:
        self.plan_origin = plan_origin
        self.vehicle_origin = vehicle_origin
        # Plan ENU -> ECEF -> vehicle NED is a rotation and a translation (geodetic
        # coordinates are only a way between them), so the map is exactly affine:
        # ned = A @ enu + b. A and b are taken once from the geodetic path itself
        # (``plan_enu_to_ned_geodetic``, the reference twin; 1 km probes, so its ~nm rounding
        # is ~1e-12 of A). The setpoint stream converts every vehicle's setpoint at every tick.
        b = self.plan_enu_to_ned_geodetic(np.zeros(3))
        probes = self.plan_enu_to_ned_geodetic(np.eye(3) * _AFFINE_PROBE_M)
        self._enu_to_ned_a = ((probes - b) / _AFFINE_PROBE_M).T  # (3, 3): columns = images
        self._enu_to_ned_b = b
        self._ned_to_enu_a = np.linalg.inv(self._enu_to_ned_a)

    def plan_enu_to_ned(self, pos_enu: ArrayLike) -> FloatArray:
        """(..., 3) metres plan ENU -> (..., 3) metres vehicle NED (the exact affine map)."""
        p = _as_points(pos_enu, "pos_enu")
        return p @ self._enu_to_ned_a.T + self._enu_to_ned_b

    def ned_to_plan_enu(self, pos_ned: ArrayLike) -> FloatArray:
        """(..., 3) metres vehicle NED -> (..., 3) metres plan ENU (the exact affine map)."""
        p = _as_points(pos_ned, "pos_ned")
        return (p - self._enu_to_ned_b) @ self._ned_to_enu_a.T

    def plan_enu_to_ned_geodetic(self, pos_enu: ArrayLike) -> FloatArray:
        """The reference twin of ``plan_enu_to_ned``, through geodetic coordinates."""
        lla = enu_to_geodetic(pos_enu, self.plan_origin)
        n, e, d = pymap3d.geodetic2ned(lla[..., 0], lla[..., 1], lla[..., 2],
                                       self.vehicle_origin.lat, self.vehicle_origin.lon,
                                       self.vehicle_origin.alt)
        return np.stack([np.asarray(n), np.asarray(e), np.asarray(d)], axis=-1)

    def ned_to_plan_enu_geodetic(self, pos_ned: ArrayLike) -> FloatArray:
        """The reference twin of ``ned_to_plan_enu``, through geodetic coordinates."""
        p = _as_points(pos_ned, "pos_ned")
        lat, lon, alt = pymap3d.ned2geodetic(p[..., 0], p[..., 1], p[..., 2],
                                             self.vehicle_origin.lat, self.vehicle_origin.lon,
                                             self.vehicle_origin.alt)
        return geodetic_to_enu(np.stack([np.asarray(lat), np.asarray(lon), np.asarray(alt)],
                                        axis=-1), self.plan_origin)

    @staticmethod
    def vector_enu_to_ned(vec_enu: ArrayLike) -> FloatArray:
        return enu_vector_to_ned(vec_enu)

    @staticmethod
    def vector_ned_to_enu(vec_ned: ArrayLike) -> FloatArray:
        return ned_vector_to_enu(vec_ned)


def yaw_from_enu_direction(dir_enu: ArrayLike) -> FloatArray:
    """Heading clockwise from north (rad) of the horizontal part of an ENU direction."""
    d = _as_points(dir_enu, "dir_enu")
    return np.arctan2(d[..., 0], d[..., 1])


def enu_direction_from_yaw_pitch(yaw_rad: ArrayLike, pitch_rad: ArrayLike) -> FloatArray:
    """Unit ENU view direction from heading (clockwise from north) and pitch (negative down)."""
    y = np.asarray(yaw_rad, dtype=np.float64)
    p = np.asarray(pitch_rad, dtype=np.float64)
    c = np.cos(p)
    return np.stack([c * np.sin(y), c * np.cos(y), np.sin(p)], axis=-1)


def wrap_angle_rad(angle_rad: ArrayLike) -> FloatArray:
    """Wrap to [-pi, pi)."""
    a = np.asarray(angle_rad, dtype=np.float64)
    return (a + math.pi) % (2 * math.pi) - math.pi
