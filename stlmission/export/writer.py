"""The export entry point: check every option, build every file's text, write them
atomically, then re-read them and certify what their consumer would fly
(``stlmission export``).
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stlmission.export.between import Pieces
from stlmission.export.certify import ExportReport, Flown, certify_export
from stlmission.export.csv import (
    PHOTO_SUFFIX,
    _check_frame,
    _check_rate,
    format_csv,
    format_photos,
    photo_table,
    sample_trajectory,
)
from stlmission.export.follower import FollowedPath, follow
from stlmission.export.frames import ExportFrame, yaw_source
from stlmission.export.geodesy import (
    GeodeticOrigin,
    enu_to_geodetic,
    enu_to_local,
    enu_to_ned,
    local_to_enu,
)
from stlmission.export.mission_items import DroneMission, drone_mission
from stlmission.export.offboard import format_offboard, hermite_pieces, read_offboard
from stlmission.export.polynomial import format_polynomial, plan_polynomial, read_polynomial
from stlmission.export.qgc import QgcOptions, ReadMission, format_qgc, geofence, qgc_plan, read_qgc
from stlmission.export.wpml import (
    WpmlOptions,
    check_wpml_options,
    pack_kmz,
    read_wpml,
    wpml_documents,
)
from stlmission.kernel._files import check_output_name, read_input_bytes, write_output
from stlmission.kernel.artefacts.documents import Document, make_provenance, validated_document
from stlmission.kernel.artefacts.io import read_text, write_text_atomic
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

#: Formats: the time-exact ones (csv, poly, px4) and the waypoint missions (qgc, wpml).
FORMATS: tuple[str, ...] = ("csv", "poly", "px4", "qgc", "wpml")
WAYPOINT_FORMATS: tuple[str, ...] = ("qgc", "wpml")
SUFFIXES = {"csv": ".csv", "poly": ".poly.csv", "px4": ".px4.csv", "qgc": ".plan", "wpml": ".kmz"}
REPORT_NAME = "export-report.json"
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")

SYNCHRONISED_START = (
    "t = 0 of every file is the plan's t = 0, the same instant for every drone: start "
    "all drones' trajectories at one time (the streaming node adds that time to the "
    "file's times)"
)


@dataclass(frozen=True)
class ExportedFile:
    """One written file: the drone, its path and how many rows or mission items."""

    drone: str
    path: Path
    count: int


@dataclass(frozen=True)
class ExportResult:
    """The written files and, when certified, the export report and where it is."""

    format: str
    folder: Path
    files: tuple[ExportedFile, ...]
    report: ExportReport | None = None
    report_path: Path | None = None
    #: A camera plan's ``<drone>.photos.csv`` (``csv`` only), ``count`` its photos.
    photos: tuple[ExportedFile, ...] = ()

    def summary(self) -> str:
        unit = {"qgc": "mission items", "wpml": "waypoints"}.get(self.format, "rows")
        parts = ", ".join(f"{f.path.name} ({f.count} {unit})" for f in self.files)
        text = f"exported {len(self.files)} {self.format} file(s) to {self.folder}: {parts}"
        if self.photos:
            text += "; photos: " + ", ".join(f"{f.path.name} ({f.count})" for f in self.photos)
        return text


def export_plan(
    plan: Plan,
    fmt: str,
    folder: str | Path,
    *,
    rate_hz: float = 20.0,
    frame: str = "enu",
    origin: GeodeticOrigin | None = None,
    heading_deg: float = 0.0,
    relative_to: str = "launch",
    ground_z_m: float | None = None,
    qgc: QgcOptions | None = None,
    wpml: WpmlOptions | None = None,
    certify: bool = True,
    plan_document: Document | None = None,
    source: str = "plan",
) -> ExportResult:
    """Write one file per drone of ``plan`` into ``folder``, then certify them.

    Every option is checked and every file's text built before anything is written, so
    bad input leaves no file (and no folder); each file is then written atomically.
    ``frame`` (enu or ned) applies to ``csv`` only (``poly`` is ENU, ``px4`` NED, a
    ``.plan`` geodetic); ``relative_to`` and ``ground_z_m`` choose the origin of the
    time-exact formats (:class:`~stlmission.export.frames.ExportFrame`); ``origin``
    (the WGS-84 position of the mission frame's origin) is required for ``qgc`` and
    ``wpml``. ``qgc`` holds the waypoint-mission options of both (``wpml`` refuses an
    acceptance radius and a start time, which WPML cannot carry); ``wpml`` the aircraft
    and camera declared in the ``.kmz``.

    With ``certify`` (the CLI always does), the files are read back and flown through
    their consumer model (:mod:`stlmission.export.certify`); the export report is
    written beside them as ``export-report.json`` (an ``stlmission/export`` artefact).

    Raises
    ------
    InputError
        Unknown format or frame, a bad rate, heading or origin, a missing origin for
        ``qgc`` or ``wpml``, an option the format cannot carry, a drone name unfit for
        a file name, or ``folder`` being a file.
    ArtefactError
        ``certify`` and the plan's formula or regions are not its mission's.
    """
    if fmt not in FORMATS:
        raise InputError(f"fmt: expected one of {', '.join(FORMATS)}, got {fmt!r}")
    _check_frame(frame)
    _check_rate(rate_hz)
    if not math.isfinite(heading_deg):
        raise InputError("heading_deg: expected a finite number of degrees")
    export_frame = ExportFrame(relative_to, heading_deg, ground_z_m)
    if fmt in WAYPOINT_FORMATS and origin is None:
        raise InputError(f"`origin` LAT,LON,ALT_M is required for `fmt` {fmt}")
    for d in plan.drones:
        # Names come from an input file and become file names: no path tricks.
        if not _NAME.match(d.name):
            raise InputError(f"drone name {d.name!r} is not an identifier; cannot name a file")

    check_output_name(folder)
    out = Path(folder)
    if out.exists() and not out.is_dir():
        raise InputError(f"{out}: exists and is not a folder")

    qgc = qgc or QgcOptions(home_z_m=ground_z_m)
    wpml = wpml or WpmlOptions()
    if fmt == "wpml":
        check_wpml_options(qgc.acceptance_radius_m, qgc.start_utc)
    missions: dict[str, DroneMission] = {}
    texts: list[tuple[str, str | bytes, int]] = []
    photo_texts: list[tuple[str, str, int]] = []
    for d in plan.drones:
        if fmt == "csv":
            table = sample_trajectory(plan, d.name, rate_hz, frame, export_frame)
            texts.append((d.name, format_csv(table), int(table.t.shape[0])))
            if plan.photos:
                photos = photo_table(plan, d.name, frame, export_frame)
                photo_texts.append((d.name, format_photos(photos), len(photos.photo)))
        elif fmt == "px4":
            table = sample_trajectory(plan, d.name, rate_hz, "ned", export_frame)
            texts.append((d.name, format_offboard(table), int(table.t.shape[0])))
        elif fmt == "poly":
            poly = plan_polynomial(plan, d.name, export_frame)
            texts.append((d.name, format_polynomial(poly), len(poly.durations)))
        elif fmt == "qgc":
            assert origin is not None
            missions[d.name] = drone_mission(plan, d.name, qgc.waypoints)
            doc = qgc_plan(plan, d.name, origin, heading_deg, qgc, missions[d.name])
            texts.append((d.name, format_qgc(doc), len(doc["mission"]["items"])))
        else:
            assert origin is not None
            options = replace(qgc.waypoints, radius_in_file=False)
            missions[d.name] = drone_mission(plan, d.name, options)
            kml, wayline = wpml_documents(
                plan, missions[d.name], origin, heading_deg, wpml, qgc.tolerance_m
            )
            texts.append((d.name, pack_kmz(kml, wayline), len(missions[d.name].waypoints)))

    out.mkdir(parents=True, exist_ok=True)
    files = []
    for name, text, count in texts:
        path = out / f"{name}{SUFFIXES[fmt]}"
        write_output(text, path)
        files.append(ExportedFile(name, path, count))
    photo_files = []
    for name, text, count in photo_texts:
        path = out / f"{name}{PHOTO_SUFFIX}"
        write_output(text, path)
        photo_files.append(ExportedFile(name, path, count))
    result = ExportResult(fmt, out, tuple(files), photos=tuple(photo_files))
    if not certify:
        return result
    if fmt in WAYPOINT_FORMATS:
        assert origin is not None
        report = _certify_waypoints(plan, result, missions, origin, heading_deg, qgc, source)
    else:
        report = _certify_timed(plan, fmt, result, export_frame, frame, origin, source)
    path = out / REPORT_NAME
    _write_report(report, path, plan_document, fmt, rate_hz, export_frame)
    return replace(result, report=report, report_path=path)


def _certify_timed(
    plan: Plan,
    fmt: str,
    result: ExportResult,
    export_frame: ExportFrame,
    axes: str,
    origin: GeodeticOrigin | None,
    source: str,
) -> ExportReport:
    """Certify the time-exact files as their consumers read them back."""
    flown: dict[str, Flown] = {}
    pieces: dict[str, Pieces] = {}
    entries: list[dict[str, Any]] = []
    notes: list[str] = []
    for f in result.files:
        text = read_text(f.path)
        offset = export_frame.offset(plan, f.drone)
        read = _reader(fmt, text, str(f.path), axes, export_frame, offset, plan, f.drone)
        flown[f.drone], pieces[f.drone] = read
        wp = plan.drone(f.drone).waypoints
        entries.append(
            {
                "drone": f.drone,
                "file": f.path.name,
                "count": f.count,
                "frame": "enu" if fmt == "poly" else "ned" if fmt == "px4" else axes,
                "origin": export_frame.origin,
                "origin_in_mission_frame_m": tuple(float(x) for x in offset),
                "heading_deg": export_frame.heading_deg,
                "start_s": wp.start_time_s,
                "planned_end_s": wp.end_time_s,
                "completion_s": wp.end_time_s,
            }
        )
        if origin is not None:
            lat, lon, h = enu_to_geodetic(export_frame.rotate_enu(offset), origin)
            notes.append(
                f"{f.drone}: the file's origin is at WGS-84 lat {float(lat):.9f}, lon "
                f"{float(lon):.9f}, ellipsoidal height {float(h):.3f} m"
            )
    for f in result.photos:
        notes.append(
            f"{f.drone}: {f.count} photos in {f.path.name} (photo = index in plan.json "
            "photos, t on the plan's clock, the camera position in the frame and about the "
            "origin of the trajectory file, yaw as its yaw column, gimbal_pitch radians up "
            "from level, task)"
        )
    return certify_export(
        plan,
        fmt,
        flown,
        entries,
        synchronised_start=SYNCHRONISED_START,
        yaw=yaw_source(plan),
        notes=notes,
        source=source,
        pieces=pieces,
    )


def _certify_waypoints(
    plan: Plan,
    result: ExportResult,
    missions: dict[str, DroneMission],
    origin: GeodeticOrigin,
    heading_deg: float,
    options: QgcOptions,
    source: str,
) -> ExportReport:
    """Certify the ``.plan`` or ``.kmz`` files: read back, flown by the waypoint follower."""
    flown: dict[str, Flown] = {}
    entries: list[dict[str, Any]] = []
    wpml = result.format == "wpml"
    for f in result.files:
        mission = missions[f.drone]
        ground = float(mission.launch_m[2])
        read: ReadMission
        if wpml:
            data = read_input_bytes(f.path)
            read = read_wpml(data, str(f.path), origin, heading_deg, mission.launch_m)
        else:
            read = read_qgc(read_text(f.path), str(f.path), origin, heading_deg, ground)
        d = plan.drone(f.drone)
        points = read.points
        # The take-off (or, replanned, the flight so far) ends over the plan's start.
        path = follow(
            points,
            mission.start_m,
            mission.start_velocity_mps,
            mission.start_s,
            mission.end_s,
            d.limits,
            lands=read.lands,
            land_z_m=ground,
        )
        flown[f.drone] = _waypoint_yaw(path, read)
        last = path.reached_s[-1] if len(path.reached_s) else mission.start_s
        radii = [p.acceptance_radius_m for p in points]
        entries.append(
            {
                "drone": f.drone,
                "file": f.path.name,
                "count": f.count,
                "frame": "wgs84",
                "origin": "launch",
                "origin_in_mission_frame_m": tuple(float(x) for x in read.home_m),
                "heading_deg": heading_deg,
                "start_s": mission.start_s,
                "planned_end_s": mission.end_s,
                "completion_s": float(last) if np.isfinite(last) else None,
                "waypoints": len(points),
                "legs_with_speed": read.legs_with_speed,
                "late_legs": sum(1 for w in mission.waypoints if w.leg_late),
                "min_acceptance_radius_m": None if wpml else min(radii),
                "max_acceptance_radius_m": None if wpml else max(radii),
                "takeoff": mission.takeoff_alt_m is not None if wpml else read.takeoff,
                "lands": read.lands,
            }
        )
    if wpml:
        start = WPML_START
        notes = [*WPML_NOTES, *_launch_notes(missions, origin, heading_deg)]
        notes.append(
            "the plan's gimbal pitch (gimbalRotate) at every waypoint and its photos "
            "(takePhoto) at the waypoints nearest them; the certificate points the gimbal "
            "by the plan's pitch rule at the flown positions"
            if plan.photos
            else "no gimbal or photo actions: the plan has no camera"
        )
        yaw = WPML_YAW if not any(d.heading is not None for d in plan.drones) else WPML_PLANNED
    else:
        _, notes = geofence(plan, origin, heading_deg)
        start = (
            f"every drone waits (MAV_CMD_NAV_DELAY) after its take-off until "
            f"{options.start_utc} UTC, the plan's t = 0"
            if options.start_utc is not None
            else "not in the files (no --start-utc): start every drone's mission so that "
            "all reach their first waypoint at one instant, the plan's t = 0 (the "
            "certificate assumes so)"
        )
        notes.append(
            "the plan's gimbal pitch (DO_GIMBAL_MANAGER_PITCHYAW) after every waypoint and "
            "its photos (IMAGE_START_CAPTURE) at the waypoints nearest them; no "
            "region-of-interest item"
            if plan.photos
            else "no region-of-interest, gimbal or camera-trigger items: the plan has no camera"
        )
        yaw = QGC_YAW
    notes.append(
        "the certificate starts at the plan's start, over the start point after the take-off, "
        "and ends at the plan's end (the landing after it is not scored)"
    )
    return certify_export(
        plan,
        result.format,
        flown,
        entries,
        synchronised_start=start,
        yaw=yaw,
        notes=notes,
        source=source,
    )


QGC_YAW = (
    "not in the file: the waypoints leave yaw to the autopilot (param 4 null); the "
    "certificate turns the nose along the course (PX4's default towards the next waypoint)"
)
WPML_START = (
    "not in the files (WPML has no time-of-day wait): start every drone's wayline so that "
    "all reach their first waypoint at one instant, the plan's t = 0 (the certificate "
    "assumes so)"
)
WPML_YAW = (
    "not planned: the plan has no yaw; waypointHeadingMode followWayline (the nose "
    "follows the course to the next waypoint)"
)
WPML_PLANNED = (
    "planned at the waypoints: smoothTransition to the camera heading's yaw at each "
    "waypoint (whole degrees from true north), turned evenly along each leg"
)
WPML_NOTES = (
    "heights are relative to the take-off point (executeHeightMode relativeToStartPoint): "
    "take off from the drone's launch point",
    "no geofence: WPML carries none (set the aircraft's altitude and distance limits)",
    "the certificate's follower stops at the holds and passes the other waypoints "
    "through (crossing the plane across the leg, or within 5 cm); it flies through the "
    "waypoint where DJI's turn (waypointTurnDampingDist before it) rounds the corner, by "
    "at most that distance. DJI publishes no reach radius, speed or acceleration profile: "
    "the follower uses the drone's limits of the mission",
)


def _launch_notes(
    missions: dict[str, DroneMission], origin: GeodeticOrigin, heading_deg: float
) -> list[str]:
    notes = []
    for name, mission in missions.items():
        lat, lon, h = enu_to_geodetic(local_to_enu(mission.launch_m, heading_deg), origin)
        notes.append(
            f"{name}: take off at WGS-84 lat {float(lat):.9f}, lon {float(lon):.9f}, "
            f"ellipsoidal height {float(h):.3f} m"
        )
    return notes


def _reader(
    fmt: str,
    text: str,
    source: str,
    axes: str,
    export_frame: ExportFrame,
    offset: np.ndarray,
    plan: Plan,
    drone: str,
) -> tuple[Flown, Pieces]:
    """The consumer's trajectory of one written file, in the mission frame, and its
    position as polynomial pieces (for the certificate between samples)."""
    heading = export_frame.heading_deg

    def local_pieces(enu: Pieces) -> Pieces:
        c = np.stack(
            [
                enu_to_local(enu.coefficients[:, :, j], heading)
                for j in range(enu.coefficients.shape[2])
            ],
            axis=2,
        )
        c[:, :, 0] += offset
        return Pieces(enu.starts, enu.durations, c)

    def to_local(
        enu_p: np.ndarray, enu_v: np.ndarray, enu_yaw: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return (
            enu_to_local(enu_p, heading) + offset,
            enu_to_local(enu_v, heading),
            enu_yaw - np.radians(heading),
        )

    if fmt == "poly":
        poly = read_polynomial(text, source)
        t0 = plan.drone(drone).waypoints.start_time_s

        def follow_poly(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            rel = np.asarray(times) - t0
            p, v = poly.evaluate(rel, 0), poly.evaluate(rel, 1)
            return to_local(p[:, :3], v[:, :3], p[:, 3])

        starts = t0 + np.concatenate([[0.0], np.cumsum(poly.durations)[:-1]])
        enu = Pieces(starts, poly.durations, poly.coefficients[:, :3, :])
        return follow_poly, local_pieces(enu)
    if fmt == "px4":
        rows = read_offboard(text, source)
        ned = True
    else:
        data = np.loadtxt(text.splitlines(), delimiter=",", skiprows=1, ndmin=2)
        rows = {
            "t": data[:, 0],
            "p": data[:, 1:4],
            "v": data[:, 4:7],
            "a": data[:, 7:10],
            "yaw": data[:, 10],
        }
        ned = axes == "ned"
    if ned:
        rows = {k: enu_to_ned(v) if k in ("p", "v", "a") else v for k, v in rows.items()}
        rows["yaw"] = np.pi / 2 - rows["yaw"]  # from north towards east -> from east
    # Rows' yaw is wrapped: unwrapped, it is interpolated linearly between rows.
    yaw = np.unwrap(rows["yaw"])

    interpolant = hermite_pieces(rows["t"], rows["p"], rows["v"], rows["a"])

    def follow_rows(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, v = interpolant.at(times)
        return to_local(p, v, np.interp(times, rows["t"], yaw))

    return follow_rows, local_pieces(interpolant)


def _waypoint_yaw(path: FollowedPath, read: ReadMission) -> Flown:
    """A waypoint follower's trajectory with the mission's yaw: each waypoint's target
    yaw, reached there and held during its hold, turned evenly along the leg to the next
    one (by the fraction of the leg flown, as WPML's ``smoothTransition``); no yaw in the
    file: None (the nose follows the course, :func:`~stlmission.export.certify.course_yaw`)."""
    targets = read.yaw_rad
    centres = np.array([w.position_m for w in read.points]).reshape(-1, 3)
    reached = np.where(np.isfinite(path.reached_s), path.reached_s, np.inf)
    departures = reached + np.array([w.hold_s for w in read.points])

    def flown(times: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        p, v = path.at(times)
        if targets is None:
            return p, v, None
        n = len(targets)
        leg = np.searchsorted(departures, times, side="right") - 1
        k = np.clip(leg, 0, max(n - 2, 0))
        a, b = centres[k], centres[np.minimum(k + 1, n - 1)]
        length2 = np.maximum(np.sum((b - a) ** 2, axis=1), 1e-12)
        fraction = np.clip(np.sum((p - a) * (b - a), axis=1) / length2, 0.0, 1.0)
        fraction = np.where(leg < 0, 0.0, np.where(leg >= n - 1, 1.0, fraction))
        yaw = targets[k] + fraction * (targets[np.minimum(k + 1, n - 1)] - targets[k])
        return p, v, yaw

    return flown


def _write_report(
    report: ExportReport,
    path: Path,
    plan_document: Document | None,
    fmt: str,
    rate_hz: float,
    export_frame: ExportFrame,
) -> None:

    options = {
        "format": fmt,
        "rate_hz": rate_hz,
        "relative_to": export_frame.origin,
        "heading_deg": export_frame.heading_deg,
        "ground_z_m": export_frame.ground_z_m,
    }
    inputs = {"plan": plan_document} if plan_document is not None else {}
    provenance = make_provenance("export", inputs, options=options)  # type: ignore[arg-type]
    document = validated_document("export", report.to_dict(), provenance)
    assert document.text is not None
    write_text_atomic(document.text, path)
