r"""Where an exported trajectory's coordinates start: the launch point or the mission frame,
and the yaw an export carries (see :mod:`stlmission.export`).

Origins
-------
``launch`` (the default)
    Each drone's own *launch point*: its home's horizontal position
    (``fleet[i].home_m`` x, y) on the ground, ``z = ground_z_m`` (by default the
    workspace floor, ``workspace.min_m[2]``). This is where a PX4 or ArduPilot vehicle
    sets its home and the origin of its local NED frame when it arms there, and the
    start a Crazyswarm ``startTrajectory(relative=True)`` is relative to. ``z`` is then
    the height above the launch point. A drone of the plan that is not in the mission's
    fleet launches below its first waypoint.
``mission``
    The mission frame itself (the tower base of the shipped missions): what a
    motion-capture arena whose world frame is the mission frame wants.

Axes: the mission frame's x axis is ``heading_deg`` from east towards north
(:mod:`stlmission.export.geodesy`), so an output point is
:math:`R(\theta)\,(p - o)` in ENU (or its NED swap), with :math:`o` the origin above.

Yaw
---
A camera mission's plan carries each drone's planned yaw
(:class:`~stlmission.maths.dynamics.Heading`, from the mission x axis): exports carry it,
turned into the export frame (``heading_deg`` added in ENU, :math:`\pi/2 -` that in
NED). A plan without a heading holds the nose along the mission x axis (yaw 0 in the
mission frame) with a yaw rate of 0. The metadata says which (:func:`yaw_source`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stlmission.export.geodesy import enu_to_ned, local_to_enu
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.model.plan import Plan

Origin = Literal["launch", "mission"]
ORIGINS: tuple[str, ...] = ("launch", "mission")

#: What the exported yaw is for a plan without a heading, written into the metadata.
YAW_SOURCE = (
    "not planned: the plan has no yaw; the nose is held along the mission x axis "
    "(yaw 0 in the mission frame) with yaw rate 0"
)
#: ... and for a camera mission's plan.
YAW_PLANNED = (
    "planned: the camera mission's heading (plan.json drones[i].heading), the same "
    "minimum-jerk primitive as the position, from the mission x axis"
)


def yaw_source(plan: Plan) -> str:
    """What an export of ``plan`` carries as yaw (its metadata's ``yaw``)."""
    return YAW_PLANNED if any(d.heading is not None for d in plan.drones) else YAW_SOURCE


@dataclass(frozen=True)
class ExportFrame:
    """The coordinates of an export: origin, heading of the mission x axis, ground z.

    ``ground_z_m`` is the local z of the launch points (None: the workspace floor).
    """

    origin: str = "launch"
    heading_deg: float = 0.0
    ground_z_m: float | None = None

    def __post_init__(self) -> None:
        if self.origin not in ORIGINS:
            raise InputError(
                f"--relative-to: expected one of {', '.join(ORIGINS)}, got {self.origin!r}"
            )
        if not math.isfinite(self.heading_deg):
            raise InputError("--heading: expected a finite number of degrees")
        if self.ground_z_m is not None and not math.isfinite(self.ground_z_m):
            raise InputError("--home-z-m: expected a finite number")

    def offset(self, plan: Plan, drone: str) -> FloatArray:
        """The mission-frame point that becomes ``(0, 0, 0)`` for ``drone``."""
        if self.origin == "mission":
            return np.zeros(3)
        return launch_point(plan, drone, self.ground_z_m)

    def to_enu(self, plan: Plan, drone: str, points: FloatArray) -> FloatArray:
        """Mission-frame points (..., 3) to the export's ENU axes about its origin."""
        return local_to_enu(
            np.asarray(points, dtype=float) - self.offset(plan, drone), self.heading_deg
        )

    def to_ned(self, plan: Plan, drone: str, points: FloatArray) -> FloatArray:
        """Mission-frame points to NED about the export's origin."""
        return enu_to_ned(self.to_enu(plan, drone, points))

    def rotate_enu(self, vectors: FloatArray) -> FloatArray:
        """Velocities, accelerations (no origin) to the export's ENU axes."""
        return local_to_enu(vectors, self.heading_deg)


def launch_point(plan: Plan, drone: str, ground_z_m: float | None = None) -> FloatArray:
    """The drone's launch point in the mission frame (see the module docs).

    For a replanned plan it is still the mission's home of the drone, never the
    drone's position when the plan was made.
    """
    mission = plan.scene.mission
    z = float(mission.workspace.lo[2]) if ground_z_m is None else float(ground_z_m)
    names = {d.name: d for d in mission.fleet}
    if drone in names:
        home = names[drone].home_m
    else:
        home = tuple(plan.drone(drone).waypoints.positions[0])
    return np.array([float(home[0]), float(home[1]), z])
