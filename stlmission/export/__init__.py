r"""Flight-plan export: files for the stacks that fly a plan, each with a certificate of
what its consumer would fly.

One file per drone in an output folder, and ``export-report.json`` beside them:

``poly`` (time-exact)
    Crazyflie / Crazyswarm2 piecewise polynomials (``uav_trajectory`` CSV, one piece
    per motion-primitive segment, 8 coefficients per axis x, y, z, yaw): the plan's
    quintic exactly (:mod:`~stlmission.export.polynomial`).
``px4`` (time-exact)
    PX4 offboard setpoints with the fields of ``px4_msgs/TrajectorySetpoint`` (NED
    position, velocity, acceleration, jerk, yaw, yaw speed) at ``rate_hz``
    (:mod:`~stlmission.export.offboard`).
``csv`` (time-exact)
    ``t,x,y,z,vx,vy,vz,ax,ay,az,yaw,yaw_rate`` at ``rate_hz``, ENU or NED, one header
    row (:mod:`~stlmission.export.csv`).
``qgc`` (waypoint mission)
    A QGroundControl ``.plan`` (:mod:`~stlmission.export.qgc`). An autopilot chooses
    its own speed profile between waypoints: the path is kept to a tolerance, the
    timing only as far as the per-leg speeds make it.
``wpml`` (waypoint mission)
    A DJI WPML ``.kmz`` (:mod:`~stlmission.export.wpml`): straight legs with a stop at
    every waypoint, per-waypoint speed, holds as ``hover`` actions.

Coordinates of the time-exact formats are about each drone's launch point by default
(:mod:`~stlmission.export.frames`). Every export is certified
(:mod:`~stlmission.export.certify`): the written files are read back, flown through
a model of their consumer and scored by the plan's full specification.

Layout
------
:mod:`~stlmission.export.geodesy` (WGS-84), :mod:`~stlmission.export.frames`
(origins, yaw), the formats above, :mod:`~stlmission.export.certify` and
:mod:`~stlmission.export.writer` (:func:`export_plan`).
"""

from stlmission.export.certify import (
    ClauseCertificate,
    ExportReport,
    FileCertificate,
    certify_export,
)
from stlmission.export.csv import (
    CSV_COLUMNS,
    CSV_DECIMALS,
    FRAMES,
    MAX_RATE_HZ,
    TrajectoryTable,
    format_csv,
    sample_times,
    sample_trajectory,
)
from stlmission.export.decimate import ExportWaypoint, decimate, simplify_path
from stlmission.export.follower import FollowedPath, MissionPoint, follow
from stlmission.export.frames import ORIGINS, YAW_SOURCE, ExportFrame, launch_point, yaw_source
from stlmission.export.geodesy import (
    WGS84_A,
    WGS84_E2,
    WGS84_F,
    GeodeticOrigin,
    ecef_to_geodetic,
    enu_to_geodetic,
    enu_to_local,
    enu_to_ned,
    geodetic_to_ecef,
    geodetic_to_enu,
    local_to_enu,
    local_to_plan_coordinates,
    plan_coordinates_to_local,
)
from stlmission.export.mission_items import (
    DroneMission,
    MissionWaypoint,
    WaypointOptions,
    drone_mission,
)
from stlmission.export.offboard import format_offboard, hermite_positions, read_offboard
from stlmission.export.polynomial import (
    PiecewisePolynomial,
    format_polynomial,
    plan_polynomial,
    read_polynomial,
)
from stlmission.export.qgc import (
    FIRMWARE_TYPES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_DELAY,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    MAV_TYPE_QUADROTOR,
    QgcOptions,
    format_qgc,
    geofence,
    qgc_plan,
    read_qgc,
)
from stlmission.export.wpml import (
    WpmlOptions,
    pack_kmz,
    read_wpml,
    unpack_kmz,
    wpml_documents,
)
from stlmission.export.writer import (
    FORMATS,
    REPORT_NAME,
    ExportedFile,
    ExportResult,
    export_plan,
)

__all__ = [
    "CSV_COLUMNS",
    "CSV_DECIMALS",
    "FIRMWARE_TYPES",
    "FORMATS",
    "FRAMES",
    "MAV_CMD_DO_CHANGE_SPEED",
    "MAV_CMD_NAV_DELAY",
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_MISSION",
    "MAV_TYPE_QUADROTOR",
    "MAX_RATE_HZ",
    "ORIGINS",
    "REPORT_NAME",
    "WGS84_A",
    "WGS84_E2",
    "WGS84_F",
    "YAW_SOURCE",
    "ClauseCertificate",
    "DroneMission",
    "ExportFrame",
    "ExportReport",
    "ExportResult",
    "ExportWaypoint",
    "ExportedFile",
    "FileCertificate",
    "FollowedPath",
    "GeodeticOrigin",
    "MissionPoint",
    "MissionWaypoint",
    "PiecewisePolynomial",
    "QgcOptions",
    "TrajectoryTable",
    "WaypointOptions",
    "WpmlOptions",
    "certify_export",
    "decimate",
    "drone_mission",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "enu_to_local",
    "enu_to_ned",
    "export_plan",
    "follow",
    "format_csv",
    "format_offboard",
    "format_polynomial",
    "format_qgc",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "geofence",
    "hermite_positions",
    "launch_point",
    "local_to_enu",
    "local_to_plan_coordinates",
    "pack_kmz",
    "plan_coordinates_to_local",
    "plan_polynomial",
    "qgc_plan",
    "read_offboard",
    "read_polynomial",
    "read_qgc",
    "read_wpml",
    "sample_times",
    "sample_trajectory",
    "simplify_path",
    "unpack_kmz",
    "wpml_documents",
    "yaw_source",
]
