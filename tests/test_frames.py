"""planner.frames: the one module that converts coordinates."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.frames import (
    VehicleFrame,
    enu_direction_from_yaw_pitch,
    enu_to_geodetic,
    enu_vector_to_ned,
    geodetic_to_enu,
    ned_vector_to_enu,
    wrap_angle_rad,
    yaw_from_enu_direction,
)
from planner.params import GeoOrigin

ORIGIN = GeoOrigin()
coord = st.floats(-2000.0, 2000.0, allow_nan=False)


@settings(max_examples=50, deadline=None)
@given(coord, coord, st.floats(-50.0, 300.0))
def test_enu_geodetic_round_trip(e: float, n: float, u: float) -> None:
    p = np.array([e, n, u])
    back = geodetic_to_enu(enu_to_geodetic(p, ORIGIN), ORIGIN)
    assert np.allclose(back, p, atol=1e-6)


def test_north_is_latitude() -> None:
    lla = enu_to_geodetic([0.0, 111.2, 0.0], ORIGIN)
    assert lla[0] == pytest.approx(ORIGIN.lat + 0.001, abs=2e-5)
    assert lla[1] == pytest.approx(ORIGIN.lon, abs=1e-9)


def test_vehicle_frames_with_different_origins() -> None:
    # A vehicle whose EKF origin lies 30 m east and 20 m north of the plan origin, 2 m higher.
    vo_lla = enu_to_geodetic([30.0, 20.0, 2.0], ORIGIN)
    vframe = VehicleFrame(ORIGIN, GeoOrigin(lat=vo_lla[0], lon=vo_lla[1], alt=vo_lla[2]))
    ned = vframe.plan_enu_to_ned([30.0, 20.0, 12.0])
    assert np.allclose(ned, [0.0, 0.0, -10.0], atol=1e-3)
    ned2 = vframe.plan_enu_to_ned([40.0, 50.0, 2.0])
    assert np.allclose(ned2, [30.0, 10.0, 0.0], atol=1e-3)
    back = vframe.ned_to_plan_enu(ned2)
    assert np.allclose(back, [40.0, 50.0, 2.0], atol=1e-6)


def test_vectors_and_headings() -> None:
    v = np.array([[1.0, 2.0, 3.0]])
    assert np.allclose(enu_vector_to_ned(v), [[2.0, 1.0, -3.0]])
    assert np.allclose(ned_vector_to_enu(enu_vector_to_ned(v)), v)
    # East is heading +90 degrees (clockwise from north).
    assert yaw_from_enu_direction([1.0, 0.0, 0.0]) == pytest.approx(math.pi / 2)
    d = enu_direction_from_yaw_pitch(math.pi / 2, -math.pi / 4)
    assert np.allclose(d, [math.sqrt(0.5), 0.0, -math.sqrt(0.5)])
    assert wrap_angle_rad(3 * math.pi) == pytest.approx(-math.pi)


def test_shape_is_checked() -> None:
    with pytest.raises(ValueError, match="pos_enu"):
        enu_to_geodetic([1.0, 2.0], ORIGIN)


@settings(max_examples=60, deadline=None)
@given(coord, coord, st.floats(-50.0, 300.0), coord, coord, st.floats(-20.0, 20.0))
def test_affine_vehicle_frame_matches_its_geodetic_twin(e: float, n: float, u: float,
                                                        oe: float, on: float,
                                                        ou: float) -> None:
    """VehicleFrame's precomputed affine map is the geodetic path (its reference twin) to
    well under a millimetre, both ways, over a few km between plan and vehicle origins."""
    lla = enu_to_geodetic([oe, on, ou], ORIGIN)
    f = VehicleFrame(ORIGIN, GeoOrigin(lat=lla[0], lon=lla[1], alt=lla[2]))
    p = np.array([[e, n, u], [n, u, e]])
    ned = f.plan_enu_to_ned(p)
    assert ned.shape == (2, 3)
    assert np.allclose(ned, f.plan_enu_to_ned_geodetic(p), atol=1e-6)
    assert np.allclose(f.ned_to_plan_enu(ned[0]), f.ned_to_plan_enu_geodetic(ned[0]),
                       atol=1e-6)
    assert np.allclose(f.ned_to_plan_enu(ned), p, atol=1e-6)
