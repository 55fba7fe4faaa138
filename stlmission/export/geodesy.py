r"""Frames and WGS-84 geodesy of the flight-plan export (:mod:`stlmission.export`).

Frames
------
The mission's world frame is assumed to be a local east-north-up (ENU) tangent frame
whose origin is the mission's ``(0, 0, 0)``: x east, y north, z up, metres. When the
mission's x axis is not east, ``heading_deg`` gives the angle from east to the
mission's x axis, counter-clockwise seen from above (towards north; a right-handed
rotation about up), so a local point :math:`(x, y, z)` is, in ENU,

.. math::

    e = x\cos\theta - y\sin\theta, \qquad n = x\sin\theta + y\cos\theta, \qquad u = z.

``heading_deg = 90`` thus means the mission's x axis points north. Velocities and
accelerations rotate the same way. The NED frame is :math:`(n, e, -u)`.

Geodetic conversion
-------------------
WGS-84 ellipsoid: semi-major axis :math:`a = 6378137` m, flattening
:math:`f = 1/298.257223563`, :math:`e^2 = f(2 - f)`. A geodetic point (latitude
:math:`\varphi`, longitude :math:`\lambda`, ellipsoidal height :math:`h`) is, in
Earth-centred Earth-fixed (ECEF) coordinates,

.. math::

    N(\varphi) &= a / \sqrt{1 - e^2 \sin^2\varphi} \\
    X &= (N + h)\cos\varphi\cos\lambda, \quad Y = (N + h)\cos\varphi\sin\lambda, \quad
    Z = \left(N (1 - e^2) + h\right)\sin\varphi .

An ENU offset :math:`(e, n, u)` about the origin :math:`(\varphi_0, \lambda_0, h_0)` is
the ECEF point :math:`X_0 + R^\top (e, n, u)^\top` with the rows of :math:`R` the local
east, north and up unit vectors

.. math::

    \hat e = (-\sin\lambda_0, \cos\lambda_0, 0), \quad
    \hat n = (-\sin\varphi_0\cos\lambda_0, -\sin\varphi_0\sin\lambda_0, \cos\varphi_0), \quad
    \hat u = (\cos\varphi_0\cos\lambda_0, \cos\varphi_0\sin\lambda_0, \sin\varphi_0).

ECEF back to geodetic uses, with :math:`p = \sqrt{X^2 + Y^2}`, the fixed-point
iteration :math:`\varphi \leftarrow \operatorname{atan2}(Z + e^2 N(\varphi)\sin\varphi, p)`
started from :math:`\operatorname{atan2}(Z, p(1 - e^2))`; it contracts by a factor of
about :math:`e^2 \approx 0.0067` per step, so 8 steps reach machine precision
(sub-micrometre) at any height an aircraft reaches, the poles included. Then
:math:`h = p\cos\varphi + Z\sin\varphi - a\sqrt{1 - e^2\sin^2\varphi}`, which has no
singularity at the poles.

Altitudes in the ``.plan`` are relative to home (MAVLink frame 3,
``MAV_FRAME_GLOBAL_RELATIVE_ALT``): ``alt = z - z_home``, with ``z_home`` the local z of
the autopilot's home (by default the drone's start position). This is the flat-Earth
offset autopilots themselves use for relative altitude; the ellipsoidal height of a
point also drops by about :math:`(x^2 + y^2)/(2R)` with distance (8 cm at 1 km), which
is deliberately *not* applied to the altitude (it is in the latitude and longitude).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError

#: WGS-84 semi-major axis (m) and flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
_GEODETIC_ITERATIONS = 8


@dataclass(frozen=True)
class GeodeticOrigin:
    """The WGS-84 position of the mission frame's origin ``(0, 0, 0)``.

    ``alt_m`` is used as the ellipsoidal height in the conversion; the ``.plan`` file's
    ``plannedHomePosition`` altitude is ``alt_m + z_home`` in the same datum (only the
    map display uses it: the mission items are relative to home).
    """

    lat_deg: float
    lon_deg: float
    alt_m: float

    def __post_init__(self) -> None:
        if not all(math.isfinite(v) for v in (self.lat_deg, self.lon_deg, self.alt_m)):
            raise InputError("--origin: expected finite numbers LAT,LON,ALT_M")
        if not -90.0 <= self.lat_deg <= 90.0:
            raise InputError(f"--origin: latitude {self.lat_deg:g} is outside [-90, 90] degrees")
        if not -180.0 <= self.lon_deg <= 180.0:
            raise InputError(f"--origin: longitude {self.lon_deg:g} is outside [-180, 180] degrees")

    @classmethod
    def parse(cls, text: str) -> GeodeticOrigin:
        """Parse ``"LAT,LON,ALT_M"`` (degrees, degrees, metres)."""
        parts = [p.strip() for p in text.split(",")]
        if len(parts) != 3:
            raise InputError(f"--origin: expected LAT,LON,ALT_M (three numbers), got {text!r}")
        try:
            lat, lon, alt = (float(p) for p in parts)
        except ValueError:
            raise InputError(
                f"--origin: expected LAT,LON,ALT_M (three numbers), got {text!r}"
            ) from None
        return cls(lat, lon, alt)


def _rotation_about_up(heading_deg: float) -> FloatArray:
    """Matrix taking mission-frame vectors to ENU (see the module docs for the sign)."""
    th = math.radians(heading_deg)
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def local_to_enu(vectors: ArrayLike, heading_deg: float = 0.0) -> FloatArray:
    """Rotate mission-frame vectors, shape (..., 3), into ENU."""
    return np.asarray(vectors, dtype=float) @ _rotation_about_up(heading_deg).T


def enu_to_local(vectors: ArrayLike, heading_deg: float = 0.0) -> FloatArray:
    """Inverse of :func:`local_to_enu`."""
    return np.asarray(vectors, dtype=float) @ _rotation_about_up(heading_deg)


def enu_to_ned(vectors: ArrayLike) -> FloatArray:
    """ENU to NED: ``(x, y, z) -> (y, x, -z)`` (an involution: also NED to ENU)."""
    v = np.asarray(vectors, dtype=float)
    return np.stack([v[..., 1], v[..., 0], -v[..., 2]], axis=-1)


def geodetic_to_ecef(lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike) -> FloatArray:
    """WGS-84 geodetic coordinates to ECEF metres, shape (..., 3)."""
    lat = np.radians(np.asarray(lat_deg, dtype=float))
    lon = np.radians(np.asarray(lon_deg, dtype=float))
    h = np.asarray(h_m, dtype=float)
    sin_lat = np.sin(lat)
    n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    x = (n + h) * np.cos(lat) * np.cos(lon)
    y = (n + h) * np.cos(lat) * np.sin(lon)
    z = (n * (1.0 - WGS84_E2) + h) * sin_lat
    return np.stack([x, y, z], axis=-1)


def ecef_to_geodetic(ecef: ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ECEF metres, shape (..., 3), to WGS-84 ``(lat_deg, lon_deg, h_m)``.

    A fixed number of fixed-point steps on the latitude (see the module docs), so the
    result is vectorised and deterministic; accurate to well below a millimetre for any
    point from a few hundred kilometres below the surface up to orbit.
    """
    xyz = np.asarray(ecef, dtype=float)
    x, y, z = xyz[..., 0], xyz[..., 1], xyz[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(_GEODETIC_ITERATIONS):
        sin_lat = np.sin(lat)
        n = WGS84_A / np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
        lat = np.arctan2(z + WGS84_E2 * n * sin_lat, p)
    sin_lat = np.sin(lat)
    h = p * np.cos(lat) + z * sin_lat - WGS84_A * np.sqrt(1.0 - WGS84_E2 * sin_lat**2)
    return np.degrees(lat), np.degrees(lon), h


def _enu_basis(origin: GeodeticOrigin) -> FloatArray:
    """Rows: the east, north and up unit vectors at ``origin``, in ECEF."""
    lat, lon = math.radians(origin.lat_deg), math.radians(origin.lon_deg)
    sl, cl, so, co = math.sin(lat), math.cos(lat), math.sin(lon), math.cos(lon)
    return np.array([[-so, co, 0.0], [-sl * co, -sl * so, cl], [cl * co, cl * so, sl]])


def enu_to_geodetic(
    enu: ArrayLike, origin: GeodeticOrigin
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """ENU offsets (m) about ``origin``, shape (..., 3), to ``(lat_deg, lon_deg, h_m)``.

    Exact on the WGS-84 ellipsoid: ENU → ECEF (a rotation and a translation) → geodetic.
    """
    x0 = geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    ecef = x0 + np.asarray(enu, dtype=float) @ _enu_basis(origin)
    return ecef_to_geodetic(ecef)


def geodetic_to_enu(
    lat_deg: ArrayLike, lon_deg: ArrayLike, h_m: ArrayLike, origin: GeodeticOrigin
) -> FloatArray:
    """Inverse of :func:`enu_to_geodetic`: ENU offsets (m), shape (..., 3)."""
    x0 = geodetic_to_ecef(origin.lat_deg, origin.lon_deg, origin.alt_m)
    return (geodetic_to_ecef(lat_deg, lon_deg, h_m) - x0) @ _enu_basis(origin).T


def local_to_plan_coordinates(
    points_m: ArrayLike, origin: GeodeticOrigin, heading_deg: float, z_home_m: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Mission-frame points to the ``.plan``'s ``(lat_deg, lon_deg, alt_rel_home_m)``.

    Latitude and longitude are those of the exact ENU point; the altitude is the flat
    offset ``z - z_home`` (see the module docs).
    """
    p = np.asarray(points_m, dtype=float)
    lat, lon, _ = enu_to_geodetic(local_to_enu(p, heading_deg), origin)
    return lat, lon, p[..., 2] - z_home_m


def plan_coordinates_to_local(
    lat_deg: ArrayLike,
    lon_deg: ArrayLike,
    alt_rel_home_m: ArrayLike,
    origin: GeodeticOrigin,
    heading_deg: float,
    z_home_m: float,
) -> FloatArray:
    """Inverse of :func:`local_to_plan_coordinates`: mission-frame points, shape (..., 3).

    The file gives z directly (``alt + z_home``) but not the ellipsoidal height the
    latitude and longitude were computed at; it is found by a Newton-like correction
    ``h ← h + (z − u(h))``, whose derivative du/dh is 1 up to the tiny tilt of the
    local vertical, so three steps are exact to far below a millimetre.
    """
    z = np.asarray(alt_rel_home_m, dtype=float) + z_home_m
    h = origin.alt_m + z
    for _ in range(3):
        enu = geodetic_to_enu(lat_deg, lon_deg, h, origin)
        h = h + (z - enu[..., 2])
    enu = geodetic_to_enu(lat_deg, lon_deg, h, origin)
    return enu_to_local(enu, heading_deg)
