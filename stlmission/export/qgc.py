"""QGroundControl ``.plan`` export (MAVLink mission items): a drone's waypoint mission
(:mod:`~stlmission.export.mission_items`) in geodetic coordinates, altitudes relative
to its launch point, with its geofence; and the reader the certificate flies it from.

Items, in order, numbered by ``doJumpId`` from 1:

- ``MAV_CMD_NAV_TAKEOFF`` (22) over the start, when the plan starts on the ground;
- ``MAV_CMD_NAV_DELAY`` (93) until the synchronised start, when ``start_utc`` is given
  (params ``[-1, hour, minute, second]``: the time of day, UTC);
- per waypoint, ``MAV_CMD_DO_CHANGE_SPEED`` (178, ground speed of the leg that ends
  there) then ``MAV_CMD_NAV_WAYPOINT`` (16) with params ``[hold_s,
  acceptance_radius_m, 0 (pass through), null (yaw: not planned), lat, lon, alt]``;
- for a camera plan, after each waypoint, ``MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW`` (1000,
  params ``[pitch_deg, null, null, null, PITCH_LOCK, 0, 0]``: the plan's gimbal pitch at
  the waypoint's time, from the horizon, negative down) and one
  ``MAV_CMD_IMAGE_START_CAPTURE`` (2000, ``[0, 0, 1, n]``: one image, sequence number n)
  per plan photo placed there (the nearer end of the leg it falls on);
- ``MAV_CMD_NAV_LAND`` (21) below the last waypoint when the plan ends in the home box.
  LAND, not RTL: RTL would first climb to the autopilot's return altitude and fly a path
  the plan never checked.

``plannedHomePosition`` is the drone's launch point (for a replanned plan too), its
altitude ``origin.alt_m + z_launch`` (only the map display uses it: items are relative
to home). The geofence has an inclusion polygon, the workspace's footprint, and an
exclusion polygon around the tower's footprint (its obstacle boxes, already inflated by
the obstacle margin) when no drone's planned path crosses it; the workspace's ceiling
is not in the file (set the autopilot's maximum altitude, PX4 ``GF_MAX_VER_DIST``).
The planned yaw is not written (param 4 is null: the autopilot's own yaw mode, which the
certificate models as the course), nor a region of interest.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.export.follower import MissionPoint
from stlmission.export.geodesy import (
    GeodeticOrigin,
    local_to_plan_coordinates,
    plan_coordinates_to_local,
)
from stlmission.export.mission_items import (
    DroneMission,
    WaypointOptions,
    drone_mission,
    gimbal_pitches_deg,
    photo_waypoints,
)
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

#: MAVLink numbers used in the plan file.
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_DELAY = 93
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW = 1000
MAV_CMD_IMAGE_START_CAPTURE = 2000
MAV_FRAME_MISSION = 2
MAV_FRAME_GLOBAL_RELATIVE_ALT = 3
MAV_TYPE_QUADROTOR = 2
#: MAV_AUTOPILOT values accepted as ``firmware``.
FIRMWARE_TYPES: dict[str, int] = {"generic": 0, "ardupilot": 3, "px4": 12}
#: QGroundControl's own altitude-mode number for "relative to launch".
_QGC_ALTITUDE_MODE_RELATIVE = 1
#: DO_CHANGE_SPEED param 1: ground speed.
_SPEED_TYPE_GROUND = 1
#: GIMBAL_MANAGER_FLAGS_PITCH_LOCK: the pitch is relative to the horizon, not the vehicle.
_GIMBAL_PITCH_LOCK = 8
_DEGREE_DECIMALS = 2
#: Items the follower does not fly: the delay (the start is synchronised by the caller),
#: the gimbal and the camera (the certificate aims by the plan's pitch rule).
_NOT_FLOWN = (MAV_CMD_NAV_DELAY, MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, MAV_CMD_IMAGE_START_CAPTURE)

#: Decimals written in the .plan: 1e-10 degree is about 11 µm on the ground.
_LATLON_DECIMALS = 10
_METRE_DECIMALS = 4
_UTC = re.compile(r"^([01][0-9]|2[0-3]):([0-5][0-9]):([0-5][0-9])$")


@dataclass(frozen=True)
class QgcOptions:
    """Choices for the ``.plan`` file: the waypoint mission's (:class:`WaypointOptions`:
    ``tolerance_m``, ``acceptance_radius_m``, ``takeoff_alt_m``, ``home_z_m`` the launch
    points' local z), ``firmware`` (``px4``, ``ardupilot`` or ``generic``: MAV_AUTOPILOT
    12, 3, 0) and ``start_utc`` (``HH:MM:SS``, the synchronised start, or None).
    """

    tolerance_m: float = 0.1
    acceptance_radius_m: float | None = None
    takeoff_alt_m: float = 1.0
    home_z_m: float | None = None
    firmware: str = "px4"
    start_utc: str | None = None

    def __post_init__(self) -> None:
        self.waypoints  # noqa: B018  (checks the mission options)
        if self.firmware not in FIRMWARE_TYPES:
            raise InputError(
                f"firmware: expected one of {', '.join(FIRMWARE_TYPES)}, got {self.firmware!r}"
            )
        if self.start_utc is not None and not _UTC.match(self.start_utc):
            raise InputError(f"start_utc: expected HH:MM:SS (UTC), got {self.start_utc!r}")

    @property
    def waypoints(self) -> WaypointOptions:
        return WaypointOptions(
            self.tolerance_m, self.acceptance_radius_m, self.takeoff_alt_m, self.home_z_m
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


def _latlon(points: FloatArray, origin: GeodeticOrigin, heading_deg: float) -> FloatArray:
    lat, lon, _ = local_to_plan_coordinates(points, origin, heading_deg, 0.0)
    return np.stack([np.atleast_1d(lat), np.atleast_1d(lon)], axis=-1)


def geofence(
    plan: Plan, origin: GeodeticOrigin, heading_deg: float
) -> tuple[dict[str, Any], list[str]]:
    """The ``geoFence`` object (see the module docs) and notes on what it leaves out."""
    ws = plan.scene.mission.workspace
    lo, hi = np.asarray(ws.lo, dtype=float), np.asarray(ws.hi, dtype=float)
    corners = np.array([[lo[0], lo[1], 0], [hi[0], lo[1], 0], [hi[0], hi[1], 0], [lo[0], hi[1], 0]])
    polygons = [_polygon(corners, origin, heading_deg, inclusion=True)]
    notes: list[str] = []
    tower = [o for o in plan.scene.obstacles if o.part == "tower"]
    if tower:
        t_lo = np.min([o.lo for o in tower], axis=0)
        t_hi = np.max([o.hi for o in tower], axis=0)
        crosses = []
        for d in plan.drones:
            wp = d.waypoints
            p = wp.evaluate(np.linspace(wp.start_time_s, wp.end_time_s, 20 * wp.segments + 1)).p
            inside = np.all((p[:, :2] >= t_lo[:2]) & (p[:, :2] <= t_hi[:2]), axis=1)
            if np.any(inside):
                crosses.append(d.name)
        if crosses:
            notes.append(
                "no exclusion fence around the tower: the planned path of "
                f"{', '.join(crosses)} crosses its footprint (above it)"
            )
        else:
            box = np.array(
                [[t_lo[0], t_lo[1], 0], [t_hi[0], t_lo[1], 0], [t_hi[0], t_hi[1], 0],
                 [t_lo[0], t_hi[1], 0]]
            )  # fmt: skip
            polygons.append(_polygon(box, origin, heading_deg, inclusion=False))
    else:
        notes.append("no exclusion fence: the scene has no tower obstacle boxes")
    return {"version": 2, "circles": [], "polygons": polygons}, notes


def _polygon(
    corners: FloatArray, origin: GeodeticOrigin, heading_deg: float, *, inclusion: bool
) -> dict[str, Any]:
    ll = _latlon(corners, origin, heading_deg)
    points = [[_r(a, _LATLON_DECIMALS), _r(b, _LATLON_DECIMALS)] for a, b in ll.tolist()]
    return {"inclusion": inclusion, "polygon": points, "version": 1}


def qgc_plan(
    plan: Plan,
    drone_name: str,
    origin: GeodeticOrigin,
    heading_deg: float = 0.0,
    options: QgcOptions | None = None,
    mission: DroneMission | None = None,
) -> dict[str, Any]:
    """The QGroundControl plan (a JSON object) of one drone (see the module docs).

    ``hoverSpeed`` and ``cruiseSpeed`` (the default speed, which the per-leg speeds
    override) are the fastest leg's.
    """
    options = options or QgcOptions()
    mission = mission or drone_mission(plan, drone_name, options.waypoints)
    ground = float(mission.launch_m[2])
    points = np.array([w.position_m for w in mission.waypoints])
    lat, lon, alt = local_to_plan_coordinates(points, origin, heading_deg, ground)
    home = _latlon(mission.launch_m, origin, heading_deg)[0]

    items: list[dict[str, Any]] = []

    def add(command: int, frame: int, params: Sequence[float | None], alt_m: float | None) -> None:
        items.append(_item(len(items) + 1, command, frame, params, alt_m))

    def ll(i: int) -> tuple[float, float]:
        return _r(lat[i], _LATLON_DECIMALS), _r(lon[i], _LATLON_DECIMALS)

    if mission.takeoff_alt_m is not None:
        takeoff = _r(mission.takeoff_alt_m, _METRE_DECIMALS)
        params = [0, 0, 0, None, *ll(0), takeoff]
        add(MAV_CMD_NAV_TAKEOFF, MAV_FRAME_GLOBAL_RELATIVE_ALT, params, takeoff)
    if options.start_utc is not None:
        h, m, s = (float(x) for x in options.start_utc.split(":"))
        add(MAV_CMD_NAV_DELAY, MAV_FRAME_MISSION, [-1, h, m, s, 0, 0, 0], None)
    # A camera plan: the gimbal to the plan's pitch on reaching each waypoint, and each
    # photo at the waypoint nearer its planned position.
    pitches = gimbal_pitches_deg(plan, mission)
    photos = photo_waypoints(plan, mission)
    shots = 0
    # The start is a waypoint too (reached at once after the take-off): the follower
    # model, which chose the leg speeds, flies the same list.
    for i in range(len(mission.waypoints)):
        w = mission.waypoints[i]
        if i > 0:
            speed = _r(max(w.speed_mps, 0.01), 3)
            add(
                MAV_CMD_DO_CHANGE_SPEED,
                MAV_FRAME_MISSION,
                [_SPEED_TYPE_GROUND, speed, -1, 0, 0, 0, 0],
                None,
            )
        a = _r(alt[i], _METRE_DECIMALS)
        params = [_r(w.hold_s, 3), _r(w.acceptance_radius_m, 4), 0, None, *ll(i), a]
        add(MAV_CMD_NAV_WAYPOINT, MAV_FRAME_GLOBAL_RELATIVE_ALT, params, a)
        if pitches is not None:
            pitch = _r(pitches[i], _DEGREE_DECIMALS)
            params = [pitch, None, None, None, _GIMBAL_PITCH_LOCK, 0, 0]
            add(MAV_CMD_DO_GIMBAL_MANAGER_PITCHYAW, MAV_FRAME_MISSION, params, None)
        for _ in range(photos.count(i)):
            shots += 1
            params = [0, 0, 1, shots, None, None, None]
            add(MAV_CMD_IMAGE_START_CAPTURE, MAV_FRAME_MISSION, params, None)
    if mission.lands:
        last = len(mission.waypoints) - 1
        add(MAV_CMD_NAV_LAND, MAV_FRAME_GLOBAL_RELATIVE_ALT, [0, 0, 0, None, *ll(last), 0.0], 0.0)
    fastest = max([w.speed_mps for w in mission.waypoints[1:]] or [0.1])
    speed = _r(max(0.1, math.ceil(fastest * 100) / 100), 3)
    fence, _ = geofence(plan, origin, heading_deg)
    return {
        "fileType": "Plan",
        "version": 1,
        "groundStation": "QGroundControl",
        "mission": {
            "version": 2,
            "firmwareType": FIRMWARE_TYPES[options.firmware],
            "vehicleType": MAV_TYPE_QUADROTOR,
            "globalPlanAltitudeMode": _QGC_ALTITUDE_MODE_RELATIVE,
            "cruiseSpeed": speed,
            "hoverSpeed": speed,
            "plannedHomePosition": [
                _r(float(home[0]), _LATLON_DECIMALS),
                _r(float(home[1]), _LATLON_DECIMALS),
                _r(origin.alt_m + ground, _METRE_DECIMALS),
            ],
            "items": items,
        },
        "geoFence": fence,
        "rallyPoints": {"version": 2, "points": []},
    }


def format_qgc(document: dict[str, Any]) -> str:
    """QGC's own layout: sorted keys, 4-space indent; NaN is never written (yaw is null)."""
    return json.dumps(document, indent=4, sort_keys=True, allow_nan=False) + "\n"


@dataclass(frozen=True, eq=False)
class ReadMission:
    """A ``.plan`` read back for the follower: its waypoints in the mission frame, whether
    it takes off and lands, its home (the launch point) in the mission frame, how many
    legs (waypoints after the first) a ``DO_CHANGE_SPEED`` just before sets, and each
    waypoint's yaw target (mission frame, unwrapped along the mission; None: none)."""

    points: tuple[MissionPoint, ...]
    takeoff: bool
    lands: bool
    home_m: FloatArray
    legs_with_speed: int
    yaw_rad: FloatArray | None = None


def read_qgc(
    text: str, source: str, origin: GeodeticOrigin, heading_deg: float, ground_z_m: float
) -> ReadMission:
    """The mission items of a ``.plan`` as the autopilot flies them.

    A ``DO_CHANGE_SPEED`` sets the speed of the legs after it; ``NAV_WAYPOINT`` params
    1, 2, 5-7 are the hold, the acceptance radius and the position relative to home.

    Raises
    ------
    InputError
        Not a QGC plan, or an item this reader does not know.
    """
    try:
        doc = json.loads(text)
        items = doc["mission"]["items"]
        home_lat, home_lon, _ = doc["mission"]["plannedHomePosition"]
    except (ValueError, KeyError, TypeError):
        raise InputError(f"{source}: $.mission: expected a QGroundControl plan") from None
    speed = float(doc["mission"]["hoverSpeed"])
    raw: list[tuple[float, float, float, float, float, float]] = []
    takeoff = lands = False
    legs_with_speed = 0
    previous = None
    for k, item in enumerate(items):
        command, params = item["command"], item["params"]
        if command == MAV_CMD_DO_CHANGE_SPEED:
            speed = float(params[1])
        elif command == MAV_CMD_NAV_WAYPOINT:
            if raw and previous == MAV_CMD_DO_CHANGE_SPEED:
                legs_with_speed += 1
            raw.append((params[4], params[5], params[6], speed, params[0], params[1]))
        elif command == MAV_CMD_NAV_TAKEOFF:
            takeoff = True
        elif command == MAV_CMD_NAV_LAND:
            lands = True
        elif command not in _NOT_FLOWN:
            raise InputError(f"{source}: $.mission.items[{k}].command: unknown command {command}")
        previous = command
    data = np.array(raw, dtype=float).reshape(-1, 6)
    local = plan_coordinates_to_local(
        data[:, 0], data[:, 1], data[:, 2], origin, heading_deg, ground_z_m
    ).reshape(-1, 3)
    points = tuple(
        MissionPoint(local[i], float(data[i, 3]), float(data[i, 4]), float(data[i, 5]))
        for i in range(len(data))
    )
    home = plan_coordinates_to_local(home_lat, home_lon, 0.0, origin, heading_deg, ground_z_m)
    return ReadMission(points, takeoff, lands, np.asarray(home, dtype=float), legs_with_speed)
