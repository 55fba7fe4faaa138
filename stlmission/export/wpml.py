r"""DJI WPML export: one ``.kmz`` per drone (a zip of ``wpmz/template.kml`` and
``wpmz/waylines.wpml``) for DJI Pilot 2 / FlightHub 2 on M300/M350-class aircraft, and
the reader the certificate flies it from.

Built from DJI's published WPML reference (Cloud API, "DJI WPML": overview,
template.kml, waylines.wpml, common elements; namespaces ``http://www.opengis.net/kml/2.2``
and ``http://www.dji.com/wpmz/1.0.2``). The drone's waypoint mission is
:func:`~stlmission.export.mission_items.drone_mission` (no radius in the file):

- ``waylines.wpml`` (the file the aircraft executes): ``wpml:missionConfig`` (fly to the
  first waypoint ``safely``, finish ``autoLand`` when the plan ends in the home box, else
  ``noAction``; ``exitOnRCLost`` ``goContinue``: the drones' timing is what keeps them
  apart), one ``Folder`` (template 0, wayline 0, ``executeHeightMode``
  ``relativeToStartPoint``) and per waypoint a ``Placemark``: ``Point`` (longitude,
  latitude, WGS-84), ``wpml:index`` from 0, ``wpml:executeHeight`` (metres above the
  take-off point), ``wpml:waypointSpeed`` (the speed **to the next waypoint**, so the
  speed of mission leg ``i + 1``), the heading and the turn. Heading: a camera plan's
  planned yaw at each waypoint (``smoothTransition``, ``waypointHeadingAngle`` in whole
  degrees from true north, clockwise; the aircraft turns evenly to the next waypoint's
  angle over the leg, the short way unless the plan turns more than half a turn there,
  then ``clockwise``/``counterClockwise`` as planned); a plan without a heading gets
  ``followWayline`` (the nose along the course). Turn: ``toPointAndStopWithDiscontinuityCurvature``
  (straight to the point and stop) at the first and last waypoint and at every hold,
  else ``toPointAndPassWithContinuityCurvature`` with ``useStraightLine`` 1 ("turns
  before the waypoint, flies through": straight legs, the corner rounded from
  ``waypointTurnDampingDist`` before the point, here half the decimation tolerance
  and under half of each adjacent leg). Stopping at every waypoint would be the
  reference's exact path, but each stop costs seconds the plan's timing does not have
  (measured: most legs late on nrel5mw_3uav). Actions: one group triggered on
  ``reachPoint`` per waypoint that has any: for a camera plan a ``gimbalRotate`` to the
  plan's gimbal pitch at the waypoint's time and a ``takePhoto`` per plan photo placed
  there (:func:`photo_waypoints`), then, at a hold, a ``hover`` of ``hoverTime`` seconds.
- ``template.kml`` (the editable template): the same mission as a ``waypoint`` template
  (``heightMode`` ``relativeToStartPoint``; per waypoint ``wpml:height`` above the
  take-off point and ``wpml:ellipsoidHeight``, the WGS-84 ellipsoidal height of the
  point from ``--origin``).

The file has no wall-clock time (``wpml:createTime`` is optional and left out) and the
zip entries are sorted with a fixed timestamp, so equal plans give equal bytes. WPML
has no time-of-day wait: all drones' waylines must be started at one instant.
"""

from __future__ import annotations

import io
import xml.etree.ElementTree as ET
import zipfile
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stlmission.export.follower import MissionPoint
from stlmission.export.geodesy import (
    GeodeticOrigin,
    enu_to_geodetic,
    local_to_enu,
    local_to_plan_coordinates,
    plan_coordinates_to_local,
)
from stlmission.export.mission_items import (
    MIN_ACCEPTANCE_RADIUS_M,
    DroneMission,
    gimbal_pitches_deg,
    photo_waypoints,
)
from stlmission.export.qgc import ReadMission
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

KML_NS = "http://www.opengis.net/kml/2.2"
WPML_NS = "http://www.dji.com/wpmz/1.0.2"
TEMPLATE_PATH = "wpmz/template.kml"
WAYLINES_PATH = "wpmz/waylines.wpml"

#: ``wpml:droneEnumValue`` of the aircraft (common elements, droneInfo).
DRONES: dict[str, int] = {"m350": 89, "m300": 60}
#: ``wpml:payloadEnumValue`` of the camera (common elements, payloadInfo).
PAYLOADS: dict[str, int] = {"h20": 42, "h20t": 43, "h20n": 61, "psdk": 65534}

#: The enumerations this export writes, each from the reference's list of values.
FLY_TO_WAYLINE_MODE = "safely"
FINISH_LAND, FINISH_NONE = "autoLand", "noAction"
EXIT_ON_RC_LOST = "goContinue"
HEADING_MODE = "followWayline"
HEADING_PLANNED = "smoothTransition"
HEADING_PATH_MODE = "followBadArc"
HEADING_CLOCKWISE, HEADING_COUNTER = "clockwise", "counterClockwise"
TURN_STOP = "toPointAndStopWithDiscontinuityCurvature"
HEIGHT_MODE = "relativeToStartPoint"
TURN_PASS = "toPointAndPassWithContinuityCurvature"
GIMBAL_PITCH_MODE = "manual"
GIMBAL_ROTATE, TAKE_PHOTO = "gimbalRotate", "takePhoto"
#: Reference ranges of ``takeOffSecurityHeight`` (m) and ``globalTransitionalSpeed`` (m/s).
TAKEOFF_SECURITY_RANGE_M = (2.0, 1500.0)
MAX_TRANSITIONAL_SPEED_MPS = 15.0

#: Decimals: 1e-10 degree is about 11 µm; heights and speeds as the .plan's.
_LATLON_DECIMALS = 10
_METRE_DECIMALS = 4
_SPEED_DECIMALS = 3
_DEGREE_DECIMALS = 2
#: The hold a reader gives a stop without a hover (s): the follower's stop.
_STOP_S = 1e-6
#: Zip entries' timestamp (the zip format's earliest): no wall clock in the file.
_ZIP_TIME = (1980, 1, 1, 0, 0, 0)


@dataclass(frozen=True)
class WpmlOptions:
    """The aircraft (``drone``: m350 or m300) and camera (``payload``: h20, h20t, h20n
    or psdk) declared in ``droneInfo`` / ``payloadInfo``."""

    drone: str = "m350"
    payload: str = "h20t"

    def __post_init__(self) -> None:
        if self.drone not in DRONES:
            raise InputError(f"drone: expected one of {', '.join(DRONES)}, got {self.drone!r}")
        if self.payload not in PAYLOADS:
            raise InputError(
                f"payload: expected one of {', '.join(PAYLOADS)}, got {self.payload!r}"
            )


def _number(value: float, decimals: int) -> str:
    """Fixed-point (never an exponent), trailing zeros dropped, never ``-0``."""
    text = f"{float(value):.{decimals}f}".rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def _sub(parent: ET.Element, tag: str, text: str | None = None) -> ET.Element:
    element = ET.SubElement(parent, f"{{{WPML_NS}}}{tag}")
    if text is not None:
        element.text = text
    return element


def _kml(parent: ET.Element, tag: str) -> ET.Element:
    return ET.SubElement(parent, f"{{{KML_NS}}}{tag}")


@dataclass(frozen=True, eq=False)
class _Point:
    lon: float
    lat: float
    height_m: float  # above the take-off point
    ellipsoid_m: float
    speed_mps: float  # to the next waypoint
    hold_s: float
    damping_m: float | None  # None: stop at the point
    heading_deg: int | None  # compass angle (None: follow the course)
    heading_path: str
    gimbal_pitch_deg: float | None  # the plan's pitch at the waypoint (None: no camera)
    photos: int  # takePhoto actions on reaching the point


def compass_deg(yaw_rad: FloatArray, heading_deg: float) -> FloatArray:
    """Mission-frame yaw (from the mission x axis, counter-clockwise) as the compass angle
    WPML uses (degrees from true north, clockwise, in (-180, 180])."""
    bearing = 90.0 - (np.degrees(np.asarray(yaw_rad, dtype=float)) + heading_deg)
    return np.asarray(180.0 - np.mod(180.0 - bearing, 360.0), dtype=float)


def compass_to_yaw(angles_deg: FloatArray, heading_deg: float) -> FloatArray:
    """Inverse of :func:`compass_deg`, modulo a full turn."""
    return np.asarray(np.radians(90.0 - np.asarray(angles_deg, dtype=float) - heading_deg))


def _points(
    plan: Plan,
    mission: DroneMission,
    origin: GeodeticOrigin,
    heading_deg: float,
    tolerance_m: float,
) -> list[_Point]:
    ground = float(mission.launch_m[2])
    positions = np.array([w.position_m for w in mission.waypoints]).reshape(-1, 3)
    lat, lon, alt = local_to_plan_coordinates(positions, origin, heading_deg, ground)
    _, _, ellipsoid = enu_to_geodetic(local_to_enu(positions, heading_deg), origin)
    legs = [w.speed_mps for w in mission.waypoints[1:]]  # leg i ends at waypoint i + 1
    lengths = np.linalg.norm(np.diff(positions, axis=0), axis=1)
    n = len(mission.waypoints)
    drone = plan.drone(mission.drone)
    heading = drone.heading
    angles: list[int | None] = [None] * n
    paths = [HEADING_PATH_MODE] * n
    planned_pitch = gimbal_pitches_deg(plan, mission)
    pitches: list[float | None] = [None] * n if planned_pitch is None else list(planned_pitch)
    times = np.array([w.waypoint.time_s for w in mission.waypoints])
    if heading is not None:
        planned = heading.evaluate(times).yaw
        angles = [round(float(a)) for a in compass_deg(planned, heading_deg)]
        for i in range(n - 1):
            # The short way unless the plan turns more than half a turn on the leg.
            turn = float(planned[i + 1] - planned[i])
            if abs(turn) > np.pi:
                paths[i] = HEADING_COUNTER if turn > 0 else HEADING_CLOCKWISE
    photos = photo_waypoints(plan, mission)
    out = []
    for i, w in enumerate(mission.waypoints):
        speed = legs[i] if i < len(legs) else (legs[-1] if legs else 0.0)
        damping = None
        if 0 < i < n - 1 and w.hold_s == 0.0:
            # The turns of two waypoints must fit in the leg between them.
            shortest = float(min(lengths[i - 1], lengths[i]))
            damping = max(1e-3, round(min(0.5 * tolerance_m, 0.45 * shortest), 3))
        out.append(
            _Point(
                float(np.atleast_1d(lon)[i]),
                float(np.atleast_1d(lat)[i]),
                float(np.atleast_1d(alt)[i]),
                float(np.atleast_1d(ellipsoid)[i]),
                max(speed, 10.0**-_SPEED_DECIMALS),
                w.hold_s,
                damping,
                angles[i],
                paths[i],
                pitches[i],
                photos.count(i),
            )
        )
    return out


def _mission_config(
    parent: ET.Element,
    plan: Plan,
    mission: DroneMission,
    options: WpmlOptions,
    *,
    waylines: bool,
) -> None:
    config = _sub(parent, "missionConfig")
    _sub(config, "flyToWaylineMode", FLY_TO_WAYLINE_MODE)
    _sub(config, "finishAction", FINISH_LAND if mission.lands else FINISH_NONE)
    _sub(config, "exitOnRCLost", EXIT_ON_RC_LOST)
    lo, hi = TAKEOFF_SECURITY_RANGE_M
    security = min(hi, max(lo, mission.takeoff_alt_m or lo))
    _sub(config, "takeOffSecurityHeight", _number(security, _METRE_DECIMALS))
    limits = plan.drone(mission.drone).limits
    transit = min(MAX_TRANSITIONAL_SPEED_MPS, float(min(limits.max_velocity_mps)))
    _sub(config, "globalTransitionalSpeed", _number(transit, _SPEED_DECIMALS))
    if waylines:
        # Required in waylines.wpml; the plan never returns home this way (finish is a
        # landing or nothing), so it is the workspace's ceiling above the launch point.
        ceiling = float(plan.scene.mission.workspace.hi[2]) - float(mission.launch_m[2])
        _sub(config, "globalRTHHeight", _number(ceiling, _METRE_DECIMALS))
    drone = _sub(config, "droneInfo")
    _sub(drone, "droneEnumValue", str(DRONES[options.drone]))
    payload = _sub(config, "payloadInfo")
    _sub(payload, "payloadEnumValue", str(PAYLOADS[options.payload]))
    _sub(payload, "payloadPositionIndex", "0")


def _placemark(folder: ET.Element, index: int, p: _Point) -> ET.Element:
    mark = _kml(folder, "Placemark")
    point = _kml(mark, "Point")
    coordinates = _kml(point, "coordinates")
    coordinates.text = f"{_number(p.lon, _LATLON_DECIMALS)},{_number(p.lat, _LATLON_DECIMALS)}"
    _sub(mark, "index", str(index))
    return mark


def _heading(parent: ET.Element, p: _Point, tag: str = "waypointHeadingParam") -> None:
    heading = _sub(parent, tag)
    _sub(heading, "waypointHeadingMode", HEADING_MODE if p.heading_deg is None else HEADING_PLANNED)
    if p.heading_deg is not None:
        _sub(heading, "waypointHeadingAngle", str(p.heading_deg))
    _sub(heading, "waypointHeadingPathMode", p.heading_path)


def _turn(mark: ET.Element, p: _Point) -> None:
    turn = _sub(mark, "waypointTurnParam")
    _sub(turn, "waypointTurnMode", TURN_STOP if p.damping_m is None else TURN_PASS)
    if p.damping_m is not None:
        _sub(turn, "waypointTurnDampingDist", _number(p.damping_m, 3))
        _sub(mark, "useStraightLine", "1")


def _has_actions(p: _Point) -> bool:
    return p.hold_s > 0 or p.gimbal_pitch_deg is not None or p.photos > 0


def _actions(mark: ET.Element, index: int, p: _Point, group_id: int) -> None:
    """One ``reachPoint`` group: the gimbal to the plan's pitch, the photos, the hold."""
    group = _sub(mark, "actionGroup")
    _sub(group, "actionGroupId", str(group_id))
    _sub(group, "actionGroupStartIndex", str(index))
    _sub(group, "actionGroupEndIndex", str(index))
    _sub(group, "actionGroupMode", "sequence")
    trigger = _sub(group, "actionTrigger")
    _sub(trigger, "actionTriggerType", "reachPoint")
    ids = iter(range(p.photos + 2))

    def action(func: str) -> ET.Element:
        element = _sub(group, "action")
        _sub(element, "actionId", str(next(ids)))
        _sub(element, "actionActuatorFunc", func)
        return _sub(element, "actionActuatorFuncParam")

    if p.gimbal_pitch_deg is not None:
        params = action(GIMBAL_ROTATE)
        for tag, value in (
            ("gimbalHeadingYawBase", "north"),
            ("gimbalRotateMode", "absoluteAngle"),
            ("gimbalPitchRotateEnable", "1"),
            ("gimbalPitchRotateAngle", _number(p.gimbal_pitch_deg, _DEGREE_DECIMALS)),
            ("gimbalRollRotateEnable", "0"),
            ("gimbalRollRotateAngle", "0"),
            ("gimbalYawRotateEnable", "0"),
            ("gimbalYawRotateAngle", "0"),
            ("gimbalRotateTimeEnable", "0"),
            ("gimbalRotateTime", "0"),
            ("payloadPositionIndex", "0"),
        ):
            _sub(params, tag, value)
    for _ in range(p.photos):
        params = action(TAKE_PHOTO)
        _sub(params, "payloadPositionIndex", "0")
        _sub(params, "fileSuffix", f"wp{index}")
        _sub(params, "useGlobalPayloadLensIndex", "1")
    if p.hold_s > 0:
        params = action("hover")
        _sub(params, "hoverTime", _number(p.hold_s, 3))


def _document(root_children: Callable[[ET.Element], None]) -> str:
    ET.register_namespace("", KML_NS)
    ET.register_namespace("wpml", WPML_NS)
    root = ET.Element(f"{{{KML_NS}}}kml")
    root_children(_kml(root, "Document"))
    ET.indent(root, space="  ")
    body = ET.tostring(root, encoding="unicode")
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + body + "\n"


def wpml_documents(
    plan: Plan,
    mission: DroneMission,
    origin: GeodeticOrigin,
    heading_deg: float = 0.0,
    options: WpmlOptions | None = None,
    tolerance_m: float = 0.1,
) -> tuple[str, str]:
    """The texts of ``template.kml`` and ``waylines.wpml`` of one drone's mission
    (``tolerance_m``: the decimation tolerance, which bounds the turns)."""
    options = options or WpmlOptions()
    points = _points(plan, mission, origin, heading_deg, tolerance_m)
    cruise = _number(max(p.speed_mps for p in points), _SPEED_DECIMALS)

    # Action group ids are unique within the file, from 0: one group per waypoint with
    # actions (a hold; a camera plan's gimbal pitch and photos).
    group_ids: list[int | None] = []
    for p in points:
        group_ids.append(sum(g is not None for g in group_ids) if _has_actions(p) else None)

    def template(doc: ET.Element) -> None:
        _mission_config(doc, plan, mission, options, waylines=False)
        folder = _kml(doc, "Folder")
        _sub(folder, "templateType", "waypoint")
        _sub(folder, "templateId", "0")
        system = _sub(folder, "waylineCoordinateSysParam")
        _sub(system, "coordinateMode", "WGS84")
        _sub(system, "heightMode", HEIGHT_MODE)
        _sub(folder, "autoFlightSpeed", cruise)
        _sub(folder, "gimbalPitchMode", GIMBAL_PITCH_MODE)
        _heading(folder, points[0], "globalWaypointHeadingParam")
        _sub(folder, "globalWaypointTurnMode", TURN_PASS)
        _sub(folder, "globalUseStraightLine", "1")
        _sub(folder, "globalHeight", _number(points[0].height_m, _METRE_DECIMALS))
        for i, p in enumerate(points):
            mark = _placemark(folder, i, p)
            _sub(mark, "useGlobalHeight", "0")
            _sub(mark, "ellipsoidHeight", _number(p.ellipsoid_m, _METRE_DECIMALS))
            _sub(mark, "height", _number(p.height_m, _METRE_DECIMALS))
            _sub(mark, "useGlobalSpeed", "0")
            _sub(mark, "waypointSpeed", _number(p.speed_mps, _SPEED_DECIMALS))
            _sub(mark, "useGlobalHeadingParam", "0")
            _heading(mark, p)
            _sub(mark, "useGlobalTurnParam", "0")
            _turn(mark, p)
            group = group_ids[i]
            if group is not None:
                _actions(mark, i, p, group)

    def waylines(doc: ET.Element) -> None:
        _mission_config(doc, plan, mission, options, waylines=True)
        folder = _kml(doc, "Folder")
        _sub(folder, "templateId", "0")
        _sub(folder, "executeHeightMode", HEIGHT_MODE)
        _sub(folder, "waylineId", "0")
        _sub(folder, "autoFlightSpeed", cruise)
        for i, p in enumerate(points):
            mark = _placemark(folder, i, p)
            _sub(mark, "executeHeight", _number(p.height_m, _METRE_DECIMALS))
            _sub(mark, "waypointSpeed", _number(p.speed_mps, _SPEED_DECIMALS))
            _heading(mark, p)
            _turn(mark, p)
            group = group_ids[i]
            if group is not None:
                _actions(mark, i, p, group)

    return _document(template), _document(waylines)


def pack_kmz(template: str, waylines: str) -> bytes:
    """The ``.kmz`` bytes: the two files, sorted, deflated, with a fixed timestamp."""
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, text in sorted({TEMPLATE_PATH: template, WAYLINES_PATH: waylines}.items()):
            info = zipfile.ZipInfo(name, date_time=_ZIP_TIME)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            archive.writestr(info, text.encode("utf-8"), compresslevel=9)
    return buffer.getvalue()


def unpack_kmz(data: bytes, source: str) -> dict[str, str]:
    """The texts of the ``.kmz``'s template and waylines files.

    Raises
    ------
    InputError
        Not a zip, or either file missing.
    """
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            return {
                name: archive.read(name).decode("utf-8") for name in (TEMPLATE_PATH, WAYLINES_PATH)
            }
    except (zipfile.BadZipFile, KeyError, UnicodeDecodeError):
        raise InputError(
            f"{source}: expected a WPML .kmz holding {TEMPLATE_PATH} and {WAYLINES_PATH}"
        ) from None


def _text(element: ET.Element, tag: str, source: str, where: str) -> str:
    child = element.find(f"{{{WPML_NS}}}{tag}")
    if child is None or child.text is None:
        raise InputError(f"{source}: {WAYLINES_PATH}: {where}: expected wpml:{tag}")
    return child.text.strip()


def read_wpml(
    data: bytes, source: str, origin: GeodeticOrigin, heading_deg: float, launch_m: FloatArray
) -> ReadMission:
    """The waylines of a ``.kmz`` as the aircraft flies them (``waylines.wpml``; the
    template is for editing): per ``Placemark`` its point, height above the take-off
    point, its ``hover`` time; the speed of the leg that ends at waypoint ``i`` is
    waypoint ``i - 1``'s ``waypointSpeed`` (to waypoint 0: ``globalTransitionalSpeed``).
    A stop (``toPointAndStopWithDiscontinuityCurvature``) is a hold; a pass-through
    waypoint (``toPointAndPassWithContinuityCurvature``, ``useStraightLine`` 1) is
    reached within :data:`~stlmission.export.mission_items.MIN_ACCEPTANCE_RADIUS_M` or
    on crossing the plane across the leg (the reference gives no radius); the rounded
    corner is not flown. The file does not say where the
    aircraft takes off: heights are read above ``launch_m`` (mission frame), the home
    returned.

    Raises
    ------
    InputError
        Not a WPML .kmz, a missing element, a height mode other than relative to the
        take-off point, or a turn mode the follower does not fly.
    """
    text = unpack_kmz(data, source)[WAYLINES_PATH]
    try:
        root = ET.fromstring(text)
    except ET.ParseError as exc:
        raise InputError(f"{source}: {WAYLINES_PATH}: not well-formed XML ({exc})") from None
    folder = root.find(f"{{{KML_NS}}}Document/{{{KML_NS}}}Folder")
    config = root.find(f"{{{KML_NS}}}Document/{{{WPML_NS}}}missionConfig")
    if folder is None or config is None:
        raise InputError(f"{source}: {WAYLINES_PATH}: expected Document/Folder and missionConfig")
    mode = _text(folder, "executeHeightMode", source, "Folder")
    if mode != HEIGHT_MODE:
        raise InputError(
            f"{source}: {WAYLINES_PATH}: Folder: executeHeightMode: expected {HEIGHT_MODE}, "
            f"got {mode!r}"
        )
    raw: list[tuple[float, float, float, float, float]] = []
    headings: list[tuple[str, float | None, str]] = []
    for k, mark in enumerate(folder.findall(f"{{{KML_NS}}}Placemark")):
        where = f"Placemark[{k}]"
        coordinates = mark.find(f"{{{KML_NS}}}Point/{{{KML_NS}}}coordinates")
        try:
            lon, lat = (float(x) for x in (getattr(coordinates, "text", None) or "").split(",")[:2])
            height = float(_text(mark, "executeHeight", source, where))
            speed = float(_text(mark, "waypointSpeed", source, where))
        except ValueError:
            raise InputError(
                f"{source}: {WAYLINES_PATH}: {where}: expected Point/coordinates "
                "'lon,lat', executeHeight and waypointSpeed numbers"
            ) from None
        try:
            hold = sum(float(h.text or 0) for h in mark.iter(f"{{{WPML_NS}}}hoverTime"))
        except ValueError:
            raise InputError(
                f"{source}: {WAYLINES_PATH}: {where}: hoverTime: expected a number"
            ) from None
        turn = mark.findtext(f"{{{WPML_NS}}}waypointTurnParam/{{{WPML_NS}}}waypointTurnMode")
        straight = mark.findtext(f"{{{WPML_NS}}}useStraightLine")
        if turn == TURN_STOP:
            # A stop: the follower stops where it holds (a hold of a microsecond).
            hold = max(hold, _STOP_S)
        elif turn != TURN_PASS or straight != "1" or hold > 0:
            raise InputError(
                f"{source}: {WAYLINES_PATH}: {where}: waypointTurnMode: the certificate "
                f"flies {TURN_STOP}, or {TURN_PASS} with useStraightLine 1 and no hover; "
                f"got {turn!r} (useStraightLine {straight!r})"
            )
        raw.append((lat, lon, height, speed, hold))
        headings.append(_read_heading(mark, source, where))
    if not raw:
        raise InputError(f"{source}: {WAYLINES_PATH}: expected at least one Placemark")
    data_ = np.array(raw, dtype=float)
    ground = float(launch_m[2])
    local = plan_coordinates_to_local(
        data_[:, 0], data_[:, 1], data_[:, 2], origin, heading_deg, ground
    ).reshape(-1, 3)
    # The first waypoint is flown to at the transitional speed (the reference's
    # globalTransitionalSpeed), the others at the previous waypoint's speed.
    transit = float(_text(config, "globalTransitionalSpeed", source, "missionConfig"))
    points = tuple(
        MissionPoint(
            local[i],
            float(data_[i - 1, 3]) if i > 0 else transit,
            float(data_[i, 4]),
            MIN_ACCEPTANCE_RADIUS_M,
        )
        for i in range(len(raw))
    )
    lands = _text(config, "finishAction", source, "missionConfig") == FINISH_LAND
    home = np.asarray(launch_m, dtype=float)
    yaw = _yaw_targets(headings, heading_deg, source)
    return ReadMission(points, True, lands, home, len(raw) - 1, yaw)


def _read_heading(mark: ET.Element, source: str, where: str) -> tuple[str, float | None, str]:
    param = mark.find(f"{{{WPML_NS}}}waypointHeadingParam")
    if param is None:
        raise InputError(f"{source}: {WAYLINES_PATH}: {where}: expected wpml:waypointHeadingParam")
    mode = _text(param, "waypointHeadingMode", source, where)
    path = _text(param, "waypointHeadingPathMode", source, where)
    if mode == HEADING_MODE:
        return mode, None, path
    if mode != HEADING_PLANNED:
        raise InputError(
            f"{source}: {WAYLINES_PATH}: {where}: waypointHeadingMode: the certificate flies "
            f"{HEADING_MODE} or {HEADING_PLANNED}, got {mode!r}"
        )
    try:
        angle = float(_text(param, "waypointHeadingAngle", source, where))
    except ValueError:
        raise InputError(
            f"{source}: {WAYLINES_PATH}: {where}: waypointHeadingAngle: expected degrees"
        ) from None
    return mode, angle, path


def _yaw_targets(
    headings: list[tuple[str, float | None, str]], heading_deg: float, source: str
) -> FloatArray | None:
    """Each waypoint's yaw (mission frame), unwrapped by each leg's path mode: the short
    way (``followBadArc``), or the stated direction; None when the nose follows the
    course."""
    modes = {mode for mode, _, _ in headings}
    if modes == {HEADING_MODE}:
        return None
    if modes != {HEADING_PLANNED}:
        raise InputError(f"{source}: {WAYLINES_PATH}: expected one heading mode for all waypoints")
    angles = compass_to_yaw(np.array([a for _, a, _ in headings], dtype=float), heading_deg)
    yaw = [float(angles[0])]
    for i in range(1, len(angles)):
        step = float(np.mod(angles[i] - yaw[-1] + np.pi, 2 * np.pi) - np.pi)  # short way
        path = headings[i - 1][2]
        if path == HEADING_COUNTER and step < 0:  # counter-clockwise seen from above
            step += 2 * np.pi
        elif path == HEADING_CLOCKWISE and step > 0:
            step -= 2 * np.pi
        yaw.append(yaw[-1] + step)
    return np.array(yaw)


def check_wpml_options(acceptance_radius_m: float | None, start_utc: str | None) -> None:
    """Refuse the ``.plan`` options WPML cannot carry (one line each)."""
    if acceptance_radius_m is not None:
        raise InputError(
            "--acceptance-radius-m: WPML has no acceptance radius; not valid with --format wpml"
        )
    if start_utc is not None:
        raise InputError(
            "--start-utc: WPML has no time-of-day wait; start every drone's wayline at one "
            "instant (not valid with --format wpml)"
        )


__all__ = [
    "DRONES",
    "KML_NS",
    "PAYLOADS",
    "TEMPLATE_PATH",
    "WAYLINES_PATH",
    "WPML_NS",
    "WpmlOptions",
    "check_wpml_options",
    "pack_kmz",
    "read_wpml",
    "unpack_kmz",
    "wpml_documents",
]
