r"""Flight-plan export: time-stamped CSV trajectories and QGroundControl ``.plan`` files.

Two formats, one file per drone in an output folder:

``csv``
    The exact trajectory, re-sampled from the motion primitives
    (:meth:`stlmission.dynamics.Waypoints.evaluate`) at a fixed rate: rows
    ``t,x,y,z,vx,vy,vz,ax,ay,az``, for offboard controllers and analysis tools. It keeps
    the timing, so it keeps the plan's guarantees (separation between drones included).
``qgc``
    A QGroundControl plan (``fileType`` ``"Plan"``, version 1; mission version 2) of
    decimated waypoints in geodetic coordinates, for autopilots flying waypoint missions
    (PX4, ArduPilot). An autopilot chooses its own speed profile between waypoints, so
    this format keeps the *path* (to a documented tolerance) and the pylon hold times,
    but not the timing: separation between drones is no longer guaranteed by the plan.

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

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stlmission import __version__
from stlmission.artefacts.io import write_text_atomic
from stlmission.errors import InputError
from stlmission.plan import DronePlan, Plan

FloatArray = NDArray[np.float64]
Frame = Literal["enu", "ned"]
ExportFormat = Literal["csv", "qgc"]

FORMATS: tuple[str, ...] = ("csv", "qgc")
FRAMES: tuple[str, ...] = ("enu", "ned")

#: WGS-84 semi-major axis (m) and flattening.
WGS84_A = 6378137.0
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
_GEODETIC_ITERATIONS = 8

#: CSV columns, and the fixed number of decimals of every value (1 µm, 1 µs).
CSV_COLUMNS = ("t", "x", "y", "z", "vx", "vy", "vz", "ax", "ay", "az")
CSV_DECIMALS = 6
MAX_RATE_HZ = 1000.0

#: MAVLink numbers used in the plan file.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_TYPE_QUADROTOR = 2
#: MAV_AUTOPILOT values accepted as ``firmware``.
FIRMWARE_TYPES: dict[str, int] = {"generic": 0, "ardupilot": 3, "px4": 12}
#: QGroundControl's own altitude-mode number for "relative to launch".
_QGC_ALTITUDE_MODE_RELATIVE = 1

#: Decimals written in the .plan: 1e-10 degree is about 11 µm on the ground.
_LATLON_DECIMALS = 10
_METRE_DECIMALS = 4
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


# --------------------------------------------------------------------------- frames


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


# --------------------------------------------------------------------------- CSV


@dataclass(frozen=True, eq=False)
class TrajectoryTable:
    """One drone's trajectory sampled at ``rate_hz`` in ``frame``.

    ``t`` (n,) in seconds on the plan's clock; ``p``, ``v``, ``a`` (n, 3).
    """

    drone: str
    frame: Frame
    heading_deg: float
    rate_hz: float
    t: FloatArray
    p: FloatArray
    v: FloatArray
    a: FloatArray


def sample_times(start_s: float, end_s: float, rate_hz: float) -> FloatArray:
    """``start + i / rate`` for ``i = 0 .. floor((end - start) * rate)``.

    The grid is the rate's, from the trajectory start; the end time is included only if
    it falls on the grid (to 1e-9 of a period, so float noise does not drop it).
    """
    count = math.floor((end_s - start_s) * rate_hz + 1e-9) + 1
    # i / rate, not a running sum: no drift over long missions.
    return start_s + np.arange(count, dtype=float) / rate_hz


def sample_trajectory(
    drone: DronePlan, rate_hz: float = 20.0, frame: Frame = "enu", heading_deg: float = 0.0
) -> TrajectoryTable:
    """Re-sample ``drone``'s motion primitives at ``rate_hz`` into ``frame``."""
    _check_rate(rate_hz)
    _check_frame(frame)
    wp = drone.waypoints
    samples = wp.evaluate(sample_times(wp.start_time_s, wp.end_time_s, rate_hz))
    p, v, a = (local_to_enu(x, heading_deg) for x in (samples.p, samples.v, samples.a))
    if frame == "ned":
        p, v, a = enu_to_ned(p), enu_to_ned(v), enu_to_ned(a)
    return TrajectoryTable(drone.name, frame, heading_deg, rate_hz, samples.t, p, v, a)


def _frame_text(frame: Frame, heading_deg: float) -> str:
    # No commas: the comment line must stay one field for CSV readers that keep it.
    if frame == "enu":
        axes = "frame=ENU (x east; y north; z up)"
    else:
        axes = "frame=NED (x north; y east; z down; converted from the mission ENU frame)"
    if heading_deg != 0.0:
        axes += f"; mission x axis rotated {heading_deg:g} deg from east towards north"
    else:
        axes += "; mission frame taken as ENU"
    return axes


def _fixed(values: FloatArray, decimals: int) -> list[str]:
    text = [f"{v:.{decimals}f}" for v in values.tolist()]
    zero = f"{0.0:.{decimals}f}"
    # "-0.000000" would make equal trajectories differ by bytes.
    return [zero if s == "-" + zero else s for s in text]


def format_csv(table: TrajectoryTable, origin: GeodeticOrigin | None = None) -> str:
    """The CSV text of ``table``: one comment line, a header line, then the rows.

    Read it with ``numpy.loadtxt(path, delimiter=",", skiprows=2)``,
    ``pandas.read_csv(path, comment="#")``, or the csv module after skipping lines that
    start with ``#``.
    """
    where = ""
    if origin is not None:
        where = (
            f"; origin lat={origin.lat_deg:.10f} lon={origin.lon_deg:.10f} "
            f"alt={origin.alt_m:.4f} m (WGS-84)"
        )
    comment = (
        f"# stlmission {__version__} plan export; drone={table.drone}; "
        f"{_frame_text(table.frame, table.heading_deg)}{where}; "
        f"metres m/s m/s^2 and seconds; rate={table.rate_hz:g} Hz; "
        "minimum-jerk primitives re-sampled"
    )
    columns = [table.t, *table.p.T, *table.v.T, *table.a.T]
    cells = [_fixed(np.asarray(c, dtype=float), CSV_DECIMALS) for c in columns]
    lines = [comment, ",".join(CSV_COLUMNS)]
    lines.extend(",".join(row) for row in zip(*cells, strict=True))
    return "\n".join(lines) + "\n"


# --------------------------------------------------------------------------- decimation


@dataclass(frozen=True, eq=False)
class ExportWaypoint:
    """A waypoint kept for a waypoint mission, in the mission frame.

    ``roles`` says why it was kept: ``start``, ``end``, ``transit`` (the path bends away
    from the straight leg by more than the tolerance), ``pylon:<task>`` (hold
    ``hold_s`` here), ``pylon_end:<task>``, ``scan_start:<task>``, ``scan_end:<task>``.
    ``leg_speed_mps`` is set on a scan start: the speed to fly the scan leg at.
    """

    time_s: float
    position_m: FloatArray
    hold_s: float
    roles: tuple[str, ...]
    leg_speed_mps: float | None = None


def _point_segment_distances(points: FloatArray, a: FloatArray, b: FloatArray) -> FloatArray:
    ab = b - a
    length2 = float(ab @ ab)
    if length2 == 0.0:
        return np.asarray(np.linalg.norm(points - a, axis=1), dtype=float)
    s = np.clip((points - a) @ ab / length2, 0.0, 1.0)
    return np.asarray(np.linalg.norm(points - (a + s[:, None] * ab), axis=1), dtype=float)


def simplify_path(points: FloatArray, tolerance_m: float) -> list[int]:
    """Indices kept by Ramer–Douglas–Peucker: every dropped point lies within
    ``tolerance_m`` of the straight leg between the kept points around it.

    The first and last points are always kept.
    """
    n = points.shape[0]
    keep = {0, n - 1}
    stack = [(0, n - 1)]
    while stack:
        i, j = stack.pop()
        if j - i < 2:
            continue
        d = _point_segment_distances(points[i + 1 : j], points[i], points[j])
        k = int(np.argmax(d))
        if d[k] > tolerance_m:
            m = i + 1 + k
            keep.add(m)
            stack.extend([(i, m), (m, j)])
    return sorted(keep)


def _dense_step(drone: DronePlan) -> float:
    # 20 samples per segment: the primitive is a quintic, well resolved at this density.
    return drone.waypoints.segment_time_s / 20.0


def decimate(plan: Plan, drone_name: str, tolerance_m: float = 0.1) -> tuple[ExportWaypoint, ...]:
    """The waypoints of ``drone_name``'s trajectory that a waypoint mission needs.

    Rule:

    1. key times: the trajectory's start and end, and the start and end of every task
       window of this drone (clipped to the trajectory);
    2. a pylon window becomes one waypoint at the plan's position at the window start
       with ``hold_s`` = the window duration, plus one at the window end only if the plan
       moved more than ``tolerance_m`` meanwhile;
    3. a blade-scan window becomes its two end points (the plan's positions at the
       window start and end), with the scan leg's speed = its planned length over its
       duration, capped at the task's maximum scan speed;
    4. between consecutive key times (transits, and inside scans) the trajectory is
       sampled densely (20 samples per segment) and simplified by Ramer–Douglas–Peucker
       with ``tolerance_m``: a bend is kept where the path leaves the straight leg by
       more than the tolerance, so the flown polyline never strays further than
       ``tolerance_m`` from the planned path (clearances shrink by at most that).
    """
    if not (math.isfinite(tolerance_m) and tolerance_m > 0):
        raise InputError(f"--tolerance-m: expected a positive number, got {tolerance_m:g}")
    drone = plan.drone(drone_name)
    wp = drone.waypoints
    t0, t1 = wp.start_time_s, wp.end_time_s
    scan_speeds = {s.name: s.max_scan_speed_mps for s in plan.scene.scans}

    # time -> [hold, roles, speed]; a window boundary shared by two windows is one point.
    keys: dict[float, list[Any]] = {}

    def key(t: float, role: str, hold: float = 0.0, speed: float | None = None) -> float:
        t = float(min(max(t, t0), t1))
        for existing in keys:
            if abs(existing - t) <= 1e-9:
                t = existing
                break
        entry = keys.setdefault(t, [0.0, [], None])
        entry[0] += hold
        entry[1].append(role)
        if speed is not None:
            entry[2] = speed
        return t

    key(t0, "start")
    pylon_spans: set[tuple[float, float]] = set()
    windows = sorted((w for w in plan.windows if w.drone == drone_name), key=lambda w: w.start_s)
    for w in windows:
        if w.end_s <= t0 or w.start_s >= t1:
            continue
        if w.kind == "pylon":
            a = key(w.start_s, f"pylon:{w.task}", hold=min(w.end_s, t1) - max(w.start_s, t0))
            b = key(w.end_s, f"pylon_end:{w.task}")
            pylon_spans.add((a, b))
        else:
            ts = sample_times(max(w.start_s, t0), min(w.end_s, t1), 1.0 / _dense_step(drone))
            pts = wp.evaluate(ts).p
            length = float(np.sum(np.linalg.norm(np.diff(pts, axis=0), axis=1)))
            duration = min(w.end_s, t1) - max(w.start_s, t0)
            speed = length / duration if duration > 0 else 0.0
            if w.task in scan_speeds:
                speed = min(speed, scan_speeds[w.task])
            key(w.start_s, f"scan_start:{w.task}", speed=speed)
            key(w.end_s, f"scan_end:{w.task}")
    key(t1, "end")

    times = sorted(keys)
    out: list[ExportWaypoint] = []

    def emit(
        t: float, roles: tuple[str, ...], hold: float = 0.0, speed: float | None = None
    ) -> None:
        out.append(ExportWaypoint(t, wp.evaluate(np.array([t])).p[0], hold, roles, speed))

    for i, t in enumerate(times):
        hold, roles, speed = keys[t]
        redundant = False
        if len(roles) == 1 and roles[0].startswith("pylon_end:") and out:
            # Still inside the target box unless the plan moved: then the point adds nothing.
            p = wp.evaluate(np.array([t])).p[0]
            redundant = float(np.linalg.norm(p - out[-1].position_m)) <= tolerance_m
        if not redundant:
            emit(t, tuple(roles), hold, speed)
        if i + 1 == len(times):
            break
        nxt = times[i + 1]
        if (t, nxt) in pylon_spans:
            continue
        ts = np.linspace(t, nxt, max(2, math.ceil((nxt - t) / _dense_step(drone)) + 1))
        pts = wp.evaluate(ts).p
        for k in simplify_path(pts, tolerance_m)[1:-1]:
            emit(float(ts[k]), ("transit",))
    return tuple(out)


# --------------------------------------------------------------------------- QGC plan


@dataclass(frozen=True)
class QgcOptions:
    """Choices for the ``.plan`` file.

    ``tolerance_m``: the decimation tolerance (:func:`decimate`). ``acceptance_radius_m``:
    each waypoint's param 2 (0 lets the autopilot use its own default).
    ``takeoff_alt_m``: the minimum takeoff altitude above home; the takeoff climbs at the
    start position to ``max(takeoff_alt_m, alt(start))``. ``home_z_m``: the local z of
    the autopilot's home, where relative altitude is zero (default: the start position's
    z — set e.g. 0 if the drone is launched from the ground below a hovering start).
    ``firmware``: ``px4``, ``ardupilot`` or ``generic`` (MAV_AUTOPILOT 12, 3, 0).
    """

    tolerance_m: float = 0.1
    acceptance_radius_m: float = 0.0
    takeoff_alt_m: float = 1.0
    home_z_m: float | None = None
    firmware: str = "px4"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise InputError(f"--tolerance-m: expected a positive number, got {self.tolerance_m:g}")
        if not (math.isfinite(self.acceptance_radius_m) and self.acceptance_radius_m >= 0):
            raise InputError(
                f"--acceptance-radius-m: expected a number >= 0, got {self.acceptance_radius_m:g}"
            )
        if not (math.isfinite(self.takeoff_alt_m) and self.takeoff_alt_m > 0):
            raise InputError(
                f"--takeoff-alt-m: expected a positive number, got {self.takeoff_alt_m:g}"
            )
        if self.home_z_m is not None and not math.isfinite(self.home_z_m):
            raise InputError("--home-z-m: expected a finite number")
        if self.firmware not in FIRMWARE_TYPES:
            raise InputError(
                f"--firmware: expected one of {', '.join(FIRMWARE_TYPES)}, got {self.firmware!r}"
            )


def _r(value: float, decimals: int) -> float:
    rounded = round(float(value), decimals)
    return 0.0 if rounded == 0.0 else rounded  # no "-0.0"


def _item(
    jump_id: int, command: int, frame: int, params: Sequence[float | None], altitude: float | None
) -> dict[str, Any]:
    item: dict[str, Any] = {
        "autoContinue": True,
        "command": command,
        "doJumpId": jump_id,
        "frame": frame,
        "params": list(params),
        "type": "SimpleItem",
    }
    if altitude is not None:
        # QGC writes these three next to every positional item; it reads files without them.
        item["AMSLAltAboveTerrain"] = None
        item["Altitude"] = altitude
        item["AltitudeMode"] = _QGC_ALTITUDE_MODE_RELATIVE
    return item


def _ends_at_home(plan: Plan, drone: DronePlan) -> bool:
    mission = plan.scene.mission
    try:
        home = np.asarray(mission.drone(drone.name).home_m, dtype=float)
    except KeyError:
        home = drone.waypoints.positions[0]
    end = drone.waypoints.positions[-1]
    return bool(np.max(np.abs(end - home)) <= mission.home_half_size_m + 1e-9)


def qgc_plan(
    plan: Plan,
    drone_name: str,
    origin: GeodeticOrigin,
    heading_deg: float = 0.0,
    options: QgcOptions | None = None,
) -> dict[str, Any]:
    """The QGroundControl plan (a JSON object) of one drone.

    Items, in order, numbered by ``doJumpId`` from 1:

    - ``MAV_CMD_NAV_TAKEOFF`` (22) at the start's latitude and longitude, to
      ``max(takeoff_alt_m, alt(start))``: the plan starts at home, so the autopilot must
      first leave the ground; the start itself is not repeated as a waypoint;
    - a ``MAV_CMD_NAV_WAYPOINT`` (16) per decimated waypoint (:func:`decimate`), params
      ``[hold_s, acceptance_radius_m, 0 (pass through), null (yaw: not planned), lat,
      lon, alt]``, with a ``MAV_CMD_DO_CHANGE_SPEED`` (178) to the scan speed after each
      scan start and back to ``hoverSpeed`` after each scan end;
    - ``MAV_CMD_NAV_LAND`` (21) at the end position if the plan ends inside the drone's
      home box (the mission formula makes it end there); otherwise the end is a plain
      waypoint and the vehicle hovers there. LAND, not RTL: RTL would first climb to the
      autopilot's return altitude and fly a path the plan never checked.

    ``hoverSpeed`` (and ``cruiseSpeed``, which multirotors ignore) is the plan's peak
    speed, the default speed between waypoints.
    """
    options = options or QgcOptions()
    drone = plan.drone(drone_name)
    wp = drone.waypoints
    start = wp.positions[0]
    z_home = float(start[2]) if options.home_z_m is None else options.home_z_m
    points = decimate(plan, drone_name, options.tolerance_m)

    dense = wp.evaluate(sample_times(wp.start_time_s, wp.end_time_s, 1.0 / _dense_step(drone)))
    hover_speed = max(0.1, math.ceil(float(np.max(np.linalg.norm(dense.v, axis=1))) * 100) / 100)

    positions = np.array([w.position_m for w in points])
    lat, lon, alt = local_to_plan_coordinates(positions, origin, heading_deg, z_home)
    home_lat, home_lon, _ = local_to_plan_coordinates(
        np.array([start[0], start[1], z_home]), origin, heading_deg, z_home
    )
    lands = _ends_at_home(plan, drone)

    items: list[dict[str, Any]] = []

    def add(command: int, frame: int, params: Sequence[float | None], alt_m: float | None) -> None:
        items.append(_item(len(items) + 1, command, frame, params, alt_m))

    def ll(i: int) -> tuple[float, float]:
        return _r(lat[i], _LATLON_DECIMALS), _r(lon[i], _LATLON_DECIMALS)

    takeoff_alt = _r(max(options.takeoff_alt_m, float(alt[0])), _METRE_DECIMALS)
    params: list[float | None] = [0, 0, 0, None, *ll(0), takeoff_alt]
    add(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, params, takeoff_alt)
    # The start is a waypoint too only if a task begins there (a hold or a scan).
    first = 0 if points[0].roles != ("start",) else 1
    last = len(points) - 1
    for i in range(first, len(points)):
        w = points[i]
        if i == last and lands:
            add(MAV_CMD_NAV_LAND, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0, 0, 0, None, *ll(i), 0.0], 0.0)
            break
        a = _r(alt[i], _METRE_DECIMALS)
        params = [_r(w.hold_s, 3), options.acceptance_radius_m, 0, None, *ll(i), a]
        add(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, params, a)
        if any(r.startswith("scan_end:") for r in w.roles):
            add(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, [1, hover_speed, -1, 0, 0, 0, 0], None)
        if w.leg_speed_mps is not None:
            speed = _r(max(w.leg_speed_mps, 0.01), 3)
            add(MAV_CMD_DO_CHANGE_SPEED, MAV_FRAME_MISSION, [1, speed, -1, 0, 0, 0, 0], None)

    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPES[options.firmware],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "globalPlanAltitudeMode": _QGC_ALTITUDE_MODE_RELATIVE,
            "cruiseSpeed": hover_speed,
            "hoverSpeed": hover_speed,
            "plannedHomePosition": [
                _r(float(home_lat), _LATLON_DECIMALS),
                _r(float(home_lon), _LATLON_DECIMALS),
                _r(origin.alt_m + z_home, _METRE_DECIMALS),
            ],
            "items": items,
        },
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": []},
    }


def format_qgc(document: dict[str, Any]) -> str:
    """QGC's own layout: sorted keys, 4-space indent; NaN is never written (yaw is null)."""
    return json.dumps(document, indent=4, sort_keys=True, allow_nan=False) + "\n"


# --------------------------------------------------------------------------- export


@dataclass(frozen=True)
class ExportedFile:
    """One written file: the drone, its path and how many rows or mission items."""

    drone: str
    path: Path
    count: int


@dataclass(frozen=True)
class ExportResult:
    format: str
    folder: Path
    files: tuple[ExportedFile, ...]

    def summary(self) -> str:
        unit = "rows" if self.format == "csv" else "mission items"
        parts = ", ".join(f"{f.path.name} ({f.count} {unit})" for f in self.files)
        return f"exported {len(self.files)} {self.format} file(s) to {self.folder}: {parts}"


def _check_rate(rate_hz: float) -> None:
    if not (math.isfinite(rate_hz) and 0 < rate_hz <= MAX_RATE_HZ):
        raise InputError(f"--rate-hz: expected a number in (0, {MAX_RATE_HZ:g}], got {rate_hz:g}")


def _check_frame(frame: str) -> None:
    if frame not in FRAMES:
        raise InputError(f"--frame: expected one of {', '.join(FRAMES)}, got {frame!r}")


def export_plan(
    plan: Plan,
    fmt: str,
    folder: str | Path,
    *,
    rate_hz: float = 20.0,
    frame: str = "enu",
    origin: GeodeticOrigin | None = None,
    heading_deg: float = 0.0,
    qgc: QgcOptions | None = None,
) -> ExportResult:
    """Write ``<drone>.csv`` or ``<drone>.plan`` for every drone of ``plan`` into ``folder``.

    Every option is checked and every file's text built before anything is written, so
    bad input leaves no file (and no folder); each file is then written atomically.
    ``frame`` applies to ``csv`` only (a ``.plan`` is geodetic); ``origin`` is required
    for ``qgc`` and, for ``csv``, only recorded in the comment line.

    Raises
    ------
    InputError
        Unknown format or frame, a bad rate, heading or origin, a missing origin for
        ``qgc``, a drone name unfit for a file name, or ``folder`` being a file.
    """
    if fmt not in FORMATS:
        raise InputError(f"--format: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    _check_frame(frame)
    _check_rate(rate_hz)
    if not math.isfinite(heading_deg):
        raise InputError("--heading: expected a finite number of degrees")
    if fmt == "qgc" and origin is None:
        raise InputError("--origin LAT,LON,ALT_M is required for --format qgc")
    for d in plan.drones:
        # Names come from an input file and become file names: no path tricks.
        if not _NAME.match(d.name):
            raise InputError(f"drone name {d.name!r} is not an identifier; cannot name a file")
    from stlmission._files import check_output_name

    check_output_name(folder)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")

    texts: list[tuple[str, str, int]] = []
    for d in plan.drones:
        if fmt == "csv":
            table = sample_trajectory(d, rate_hz, frame, heading_deg)  # type: ignore[arg-type]
            texts.append((d.name, format_csv(table, origin), int(table.t.shape[0])))
        else:
            assert origin is not None
            doc = qgc_plan(plan, d.name, origin, heading_deg, qgc)
            texts.append((d.name, format_qgc(doc), len(doc["mission"]["items"])))

    out.mkdir(parents=True, exist_ok=True)
    suffix = ".csv" if fmt == "csv" else ".plan"
    files = []
    for name, text, count in texts:
        path = out / f"{name}{suffix}"
        write_text_atomic(text, path)
        files.append(ExportedFile(name, path, count))
    return ExportResult(fmt, out, tuple(files))
