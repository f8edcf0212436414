"""The geodetic origin of a scene's ENU frame (``GeoOrigin``): where the plan is on the
Earth (planner.frames converts with it).
"""

from __future__ import annotations

from pydantic import Field

from planner.params.base import _Model

__all__ = ["GeoOrigin"]


class GeoOrigin(_Model):
    """Geodetic position of the scene's ENU (0, 0, 0). Default: PX4 SITL's default home."""

    lat: float = Field(47.397742, ge=-90.0, le=90.0)
    lon: float = Field(8.545594, ge=-180.0, le=180.0)
    alt: float = Field(489.4, ge=-500.0, le=9000.0, description="metres above the WGS84 ellipsoid")
