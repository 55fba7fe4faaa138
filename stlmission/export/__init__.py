r"""Flight-plan export: time-stamped CSV trajectories and QGroundControl ``.plan`` files.

Two formats, one file per drone in an output folder:

``csv``
    The exact trajectory, re-sampled from the motion primitives
    (:meth:`stlmission.maths.dynamics.Waypoints.evaluate`) at a fixed rate: rows
    ``t,x,y,z,vx,vy,vz,ax,ay,az``, for offboard controllers and analysis tools. It keeps
    the timing, so it keeps the plan's guarantees (separation between drones included).
``qgc``
    A QGroundControl plan (``fileType`` ``"Plan"``, version 1; mission version 2) of
    decimated waypoints in geodetic coordinates, for autopilots flying waypoint missions
    (PX4, ArduPilot). An autopilot chooses its own speed profile between waypoints, so
    this format keeps the *path* (to a documented tolerance) and the pylon hold times,
    but not the timing: separation between drones is no longer guaranteed by the plan.

Layout
------
:mod:`~stlmission.export.geodesy` (frames, WGS-84 conversion, relative altitudes; the
conventions are documented there), :mod:`~stlmission.export.csv` (re-sampled
trajectories), :mod:`~stlmission.export.qgc` (decimation and the ``.plan`` file) and
:mod:`~stlmission.export.writer` (:func:`export_plan`, which checks everything before
writing anything).
"""

from stlmission.export.csv import (
    CSV_COLUMNS,
    CSV_DECIMALS,
    FRAMES,
    MAX_RATE_HZ,
    Frame,
    TrajectoryTable,
    format_csv,
    sample_times,
    sample_trajectory,
)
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
from stlmission.export.qgc import (
    FIRMWARE_TYPES,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL_RELATIVE_ALT,
    MAV_FRAME_MISSION,
    MAV_TYPE_QUADROTOR,
    ExportWaypoint,
    QgcOptions,
    decimate,
    format_qgc,
    qgc_plan,
    simplify_path,
)
from stlmission.export.writer import (
    FORMATS,
    ExportedFile,
    ExportFormat,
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
    "MAV_CMD_NAV_LAND",
    "MAV_CMD_NAV_TAKEOFF",
    "MAV_CMD_NAV_WAYPOINT",
    "MAV_FRAME_GLOBAL_RELATIVE_ALT",
    "MAV_FRAME_MISSION",
    "MAV_TYPE_QUADROTOR",
    "MAX_RATE_HZ",
    "WGS84_A",
    "WGS84_E2",
    "WGS84_F",
    "ExportFormat",
    "ExportResult",
    "ExportWaypoint",
    "ExportedFile",
    "Frame",
    "GeodeticOrigin",
    "QgcOptions",
    "TrajectoryTable",
    "decimate",
    "ecef_to_geodetic",
    "enu_to_geodetic",
    "enu_to_local",
    "enu_to_ned",
    "export_plan",
    "format_csv",
    "format_qgc",
    "geodetic_to_ecef",
    "geodetic_to_enu",
    "local_to_enu",
    "local_to_plan_coordinates",
    "plan_coordinates_to_local",
    "qgc_plan",
    "sample_times",
    "sample_trajectory",
    "simplify_path",
]
