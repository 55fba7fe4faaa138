"""WGS-84 conversions: known points, identities of the ellipsoid, and round trips."""

from __future__ import annotations

import math

import numpy as np
import pytest

from stlmission.export import (
    WGS84_A,
    WGS84_E2,
    WGS84_F,
    GeodeticOrigin,
    ecef_to_geodetic,
    enu_to_geodetic,
    enu_to_ned,
    geodetic_to_ecef,
    geodetic_to_enu,
    local_to_enu,
    local_to_plan_coordinates,
    plan_coordinates_to_local,
)
from stlmission.kernel.errors import InputError

ORIGINS = [
    GeodeticOrigin(0.0, 0.0, 0.0),
    GeodeticOrigin(47.3977419, 8.545594, 487.989),  # QGC's documentation example home
    GeodeticOrigin(-33.8688, 151.2093, 58.0),
    GeodeticOrigin(89.999, -120.0, 2800.0),
    GeodeticOrigin(64.1466, -21.9426, -30.0),
]


def test_ellipsoid_identities() -> None:
    b = WGS84_A * (1.0 - WGS84_F)
    assert b == pytest.approx(6356752.314245, abs=1e-6)  # the published polar radius
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A, 0.0, 0.0], atol=1e-9)
    np.testing.assert_allclose(geodetic_to_ecef(0.0, 90.0, 0.0), [0.0, WGS84_A, 0.0], atol=1e-6)
    np.testing.assert_allclose(geodetic_to_ecef(90.0, 0.0, 0.0), [0.0, 0.0, b], atol=1e-6)
    np.testing.assert_allclose(geodetic_to_ecef(-90.0, 0.0, 100.0), [0.0, 0.0, -b - 100], atol=1e-6)
    lat, lon, h = ecef_to_geodetic(np.array([[0.0, 0.0, b + 5.0], [0.0, WGS84_A + 7.0, 0.0]]))
    np.testing.assert_allclose(lat, [90.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(lon[1], 90.0, atol=1e-12)
    np.testing.assert_allclose(h, [5.0, 7.0], atol=1e-6)


def test_one_kilometre_at_the_equator() -> None:
    origin = GeodeticOrigin(0.0, 0.0, 0.0)
    lat, lon, h = enu_to_geodetic(np.array([1000.0, 0.0, 0.0]), origin)
    assert float(lon) == pytest.approx(0.0089831528, abs=1e-10)
    assert float(lat) == pytest.approx(0.0, abs=1e-12)
    # The tangent plane rises above the sphere by d²/(2a).
    assert float(h) == pytest.approx(1000.0**2 / (2 * WGS84_A), abs=1e-6)
    # North: the meridian radius of curvature at the equator is a(1 - e²).
    lat, _, _ = enu_to_geodetic(np.array([0.0, 1000.0, 0.0]), origin)
    assert float(lat) == pytest.approx(math.degrees(1000.0 / (WGS84_A * (1 - WGS84_E2))), rel=1e-7)


@pytest.mark.parametrize("origin", ORIGINS)
def test_the_origin_maps_to_itself(origin: GeodeticOrigin) -> None:
    lat, lon, h = enu_to_geodetic(np.zeros(3), origin)
    assert float(lat) == pytest.approx(origin.lat_deg, abs=1e-11)
    assert float(lon) == pytest.approx(origin.lon_deg, abs=1e-11)
    assert float(h) == pytest.approx(origin.alt_m, abs=1e-6)


def test_ecef_round_trip_everywhere() -> None:
    rng = np.random.default_rng(1)
    lat = np.concatenate([rng.uniform(-90, 90, 500), [90.0, -90.0, 0.0]])
    lon = np.concatenate([rng.uniform(-180, 180, 500), [0.0, 45.0, 180.0]])
    h = np.concatenate([rng.uniform(-500, 20000, 500), [0.0, 10.0, -10.0]])
    lat2, lon2, h2 = ecef_to_geodetic(geodetic_to_ecef(lat, lon, h))
    np.testing.assert_allclose(lat2, lat, atol=1e-10)  # 1e-10 degree ≈ 11 µm
    np.testing.assert_allclose(h2, h, atol=1e-6)
    polar = np.abs(lat) > 89.9999
    dlon = (lon2 - lon + 180) % 360 - 180
    assert np.all(np.abs(dlon[~polar]) < 1e-10)


@pytest.mark.parametrize("origin", ORIGINS)
def test_enu_round_trip_at_kilometre_range(origin: GeodeticOrigin) -> None:
    rng = np.random.default_rng(2)
    enu = rng.uniform([-5000, -5000, -50], [5000, 5000, 500], (200, 3))
    back = geodetic_to_enu(*enu_to_geodetic(enu, origin), origin)
    np.testing.assert_allclose(back, enu, atol=1e-6)


@pytest.mark.parametrize("heading", [0.0, 37.5, -90.0, 200.0])
def test_plan_coordinates_round_trip_to_millimetres(heading: float) -> None:
    origin = ORIGINS[1]
    rng = np.random.default_rng(3)
    local = rng.uniform([-2000, -2000, 0], [2000, 2000, 200], (100, 3))
    lat, lon, alt = local_to_plan_coordinates(local, origin, heading, z_home_m=0.5)
    np.testing.assert_allclose(alt, local[:, 2] - 0.5)  # altitude is the flat offset
    back = plan_coordinates_to_local(lat, lon, alt, origin, heading, z_home_m=0.5)
    np.testing.assert_allclose(back, local, atol=1e-6)


def test_heading_sign_and_ned() -> None:
    # 90° from east towards north: the mission's x axis points north.
    np.testing.assert_allclose(local_to_enu([1.0, 0.0, 2.0], 90.0), [0.0, 1.0, 2.0], atol=1e-15)
    np.testing.assert_allclose(local_to_enu([0.0, 1.0, 0.0], 90.0), [-1.0, 0.0, 0.0], atol=1e-15)
    np.testing.assert_allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    origin = GeodeticOrigin(10.0, 20.0, 0.0)
    north = enu_to_geodetic(local_to_enu([100.0, 0.0, 0.0], 90.0), origin)
    assert float(north[0]) > origin.lat_deg
    assert float(north[1]) == pytest.approx(origin.lon_deg, abs=1e-12)


@pytest.mark.parametrize("text", ["47.3,8.5", "a,b,c", "91,0,0", "0,181,0", "nan,0,0", "1,2,3,4"])
def test_bad_origins_are_input_errors(text: str) -> None:
    with pytest.raises(InputError, match="--origin"):
        GeodeticOrigin.parse(text)
