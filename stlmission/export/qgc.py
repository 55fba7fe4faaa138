"""QGroundControl ``.plan`` export: the trajectory decimated to the waypoints a waypoint
mission needs, in geodetic coordinates relative to home (see :mod:`stlmission.export`).
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.export.csv import sample_times
from stlmission.export.geodesy import GeodeticOrigin, local_to_plan_coordinates
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import Grid
from stlmission.model.plan import DronePlan, Plan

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


#: Samples per segment of the dense path the decimation simplifies: the primitive is a
#: quintic, well resolved at this density.
DENSE_PER_SEGMENT = 20


def _dense_grid(drone: DronePlan) -> Grid:
    return Grid(drone.waypoints.segment_time_s, DENSE_PER_SEGMENT)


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
            ts = sample_times(max(w.start_s, t0), min(w.end_s, t1), _dense_grid(drone).rate_hz)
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
        ts = np.linspace(t, nxt, max(2, math.ceil((nxt - t) / _dense_grid(drone).period_s) + 1))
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

    dense = wp.evaluate(sample_times(wp.start_time_s, wp.end_time_s, _dense_grid(drone).rate_hz))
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
