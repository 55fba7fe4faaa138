r"""A drone's plan as a waypoint mission: the waypoints a waypoint mission needs, the
speed of each leg, holds, acceptance radii, take-off and landing, and the geofence.
Shared by the QGroundControl export (:mod:`~stlmission.export.qgc`).

Rules
-----
* Waypoints: :func:`~stlmission.export.decimate.decimate` (task-window ends, pylon holds,
  Ramer–Douglas–Peucker within ``tolerance_m`` of the planned path). A leg shorter than
  the tolerance (a hover) becomes hold time on the waypoint before it.
* Leg speed: each leg's speed is chosen so that the certificate's follower model
  (:mod:`~stlmission.export.follower`: the drone's acceleration limits, braking to the
  corner speed, the acceptance radius) reaches the leg's end at its planned time
  (:func:`_calibrate`). A leg that no speed within the drone's limit flies in time is
  *late* and counted.
* Acceptance radius: each waypoint serves a region: a pylon target box, a blade-scan
  tube, the home box, or, for a transit bend, the decimation tolerance. Its *margin* is
  the distance from the planned waypoint to that region's boundary (box: the smallest
  face distance; tube: the tube radius minus the distance to the scan path); the
  default radius is half of it, at least 5 cm (PX4's smallest ``NAV_ACC_RAD``). A
  radius given by the user applies to every waypoint and is refused where it exceeds a
  region's margin. A mission whose file carries no radius (``radius_in_file`` false,
  DJI WPML) is flown with :data:`MIN_ACCEPTANCE_RADIUS_M` (or the plane through a
  pass-through waypoint).
* Take-off: when the plan starts inside the drone's home box (a mission from the
  ground), a take-off over the start to ``max(takeoff_alt_m, z_start - z_launch)``;
  a replanned plan that starts in the air has none. Landing: when the plan ends inside
  the home box, a landing after the last waypoint.
* Home: the drone's launch point (:func:`~stlmission.export.frames.launch_point`),
  also for a replanned plan; every altitude is relative to it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from stlmission.export.decimate import ExportWaypoint, decimate
from stlmission.export.follower import Follower, FollowerState, MissionPoint, follow
from stlmission.export.frames import launch_point
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import Limits, Waypoints, directional_limits
from stlmission.model.aiming import gimbal_pitch
from stlmission.model.plan import Plan

#: Smallest acceptance radius written (PX4's NAV_ACC_RAD minimum).
MIN_ACCEPTANCE_RADIUS_M = 0.05


@dataclass(frozen=True, eq=False)
class MissionWaypoint:
    """One waypoint of the mission, with the leg that ends here.

    ``region`` names what the waypoint serves (``pylon:<task>``, ``scan:<task>``,
    ``home``, ``transit``) and ``margin_m`` its distance to that region's boundary;
    ``leg_planned_s`` the leg's planned duration and ``leg_late`` whether no speed makes
    it in time.
    """

    waypoint: ExportWaypoint
    speed_mps: float
    acceptance_radius_m: float
    region: str
    margin_m: float
    leg_planned_s: float
    leg_late: bool

    @property
    def position_m(self) -> FloatArray:
        return self.waypoint.position_m

    @property
    def hold_s(self) -> float:
        return self.waypoint.hold_s


@dataclass(frozen=True, eq=False)
class DroneMission:
    """A drone's waypoint mission in the mission frame (see the module docs)."""

    drone: str
    launch_m: FloatArray
    start_m: FloatArray
    start_velocity_mps: FloatArray
    start_s: float
    end_s: float
    takeoff_alt_m: float | None
    waypoints: tuple[MissionWaypoint, ...]
    lands: bool


@dataclass(frozen=True)
class WaypointOptions:
    """Choices of a waypoint mission.

    ``tolerance_m``: the decimation tolerance. ``acceptance_radius_m``: one radius for
    every waypoint (None: derived per waypoint from its region). ``takeoff_alt_m``: the
    lowest take-off altitude above the launch point. ``ground_z_m``: the launch points'
    local z (None: the workspace floor). ``radius_in_file``: the mission file carries
    each waypoint's acceptance radius (false for DJI WPML: the follower then uses
    :data:`MIN_ACCEPTANCE_RADIUS_M`).
    """

    tolerance_m: float = 0.1
    acceptance_radius_m: float | None = None
    takeoff_alt_m: float = 1.0
    ground_z_m: float | None = None
    radius_in_file: bool = True

    def __post_init__(self) -> None:
        if not (math.isfinite(self.tolerance_m) and self.tolerance_m > 0):
            raise InputError(f"tolerance_m: expected a positive number, got {self.tolerance_m:g}")
        r = self.acceptance_radius_m
        if r is not None and not (math.isfinite(r) and r > 0):
            raise InputError(f"acceptance_radius_m: expected a number > 0, got {r:g}")
        if not (math.isfinite(self.takeoff_alt_m) and self.takeoff_alt_m > 0):
            raise InputError(
                f"takeoff_alt_m: expected a positive number, got {self.takeoff_alt_m:g}"
            )
        if self.ground_z_m is not None and not math.isfinite(self.ground_z_m):
            raise InputError("home_z_m: expected a finite number")


def _home_box(plan: Plan, drone: str) -> tuple[FloatArray, float] | None:
    mission = plan.scene.mission
    for d in mission.fleet:
        if d.name == drone:
            return np.asarray(d.home_m, dtype=float), float(mission.home_half_size_m)
    return None


def _box_margin(p: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    return float(np.min(np.minimum(p - lo, hi - p)))


def _region(plan: Plan, drone: str, w: ExportWaypoint, tolerance_m: float) -> tuple[str, float]:
    """The region ``w`` serves and its margin (see the module docs)."""
    p = w.position_m
    pylons = {t.name: t for t in plan.scene.pylons}
    scans = {s.name: s for s in plan.scene.scans}
    for role in w.roles:
        kind, _, task = role.partition(":")
        if kind in ("pylon", "pylon_end") and task in pylons:
            t = pylons[task]
            return f"pylon:{task}", _box_margin(p, np.asarray(t.lo), np.asarray(t.hi))
        if kind in ("scan_start", "scan_end") and task in scans:
            s = scans[task]
            path = np.asarray(s.path().points, dtype=float)
            return f"scan:{task}", s.tube_radius() - _polyline_distance(p, path)
    if any(r in ("start", "end") for r in w.roles):
        home = _home_box(plan, drone)
        if home is not None:
            centre, half = home
            return "home", _box_margin(p, centre - half, centre + half)
    return "transit", tolerance_m


def _polyline_distance(p: FloatArray, points: FloatArray) -> float:
    a, b = points[:-1], points[1:]
    ab = b - a
    length2 = np.maximum(np.sum(ab * ab, axis=1), 1e-300)
    s = np.clip(np.sum((p - a) * ab, axis=1) / length2, 0.0, 1.0)
    return float(np.min(np.linalg.norm(p - (a + s[:, None] * ab), axis=1)))


def _merge_hovers(points: tuple[ExportWaypoint, ...], tolerance_m: float) -> list[ExportWaypoint]:
    """Fold a leg shorter than the tolerance into the hold of the waypoint before it, and
    split a pylon window with a kept ``pylon_end`` into a hold and the leg to it."""
    out = [points[0]]
    for w in points[1:]:
        prev = out[-1]
        if any(r.startswith("pylon_end:") for r in w.roles) and prev.hold_s > 0:
            # Half the window held at the box's entry, half flown to where the plan
            # leaves it: both inside, and the entry is a stop, as a hold is.
            out[-1] = prev = replace(prev, hold_s=0.5 * prev.hold_s)
        if float(np.linalg.norm(w.position_m - prev.position_m)) < tolerance_m:
            out[-1] = replace(
                prev, hold_s=w.time_s - prev.time_s + w.hold_s, roles=prev.roles + w.roles
            )
        else:
            out.append(w)
    return out


def drone_mission(plan: Plan, drone: str, options: WaypointOptions | None = None) -> DroneMission:
    """``drone``'s waypoint mission (see the module docs).

    Raises
    ------
    InputError
        ``options.acceptance_radius_m`` exceeds the margin of a region a waypoint serves.
    """
    options = options or WaypointOptions()
    d = plan.drone(drone)
    wp = d.waypoints
    launch = launch_point(plan, drone, options.ground_z_m)
    decimated = _merge_hovers(decimate(plan, drone, options.tolerance_m), options.tolerance_m)
    home = _home_box(plan, drone)

    def in_home(p: FloatArray) -> bool:
        return home is not None and bool(np.max(np.abs(p - home[0])) <= home[1] + 1e-9)

    takeoff = None
    start = wp.positions[0]
    if in_home(start):
        takeoff = max(options.takeoff_alt_m, float(start[2] - launch[2]))
    regions = []
    for w in decimated:
        region, margin = _region(plan, drone, w, options.tolerance_m)
        if options.acceptance_radius_m is not None:
            radius = options.acceptance_radius_m
            if region != "transit" and radius > margin:
                raise InputError(
                    f"acceptance_radius_m: {radius:g} m is larger than the {margin:.3g} m "
                    f"from {drone}'s waypoint at t = {w.time_s:.2f} s to the boundary of the "
                    f"region it serves ({region})"
                )
        elif not options.radius_in_file:
            radius = MIN_ACCEPTANCE_RADIUS_M
        else:
            radius = max(MIN_ACCEPTANCE_RADIUS_M, 0.5 * margin)
        regions.append((region, margin, radius))
    positions = np.array([w.position_m for w in decimated])
    holds = [w.hold_s for w in decimated]
    legs = []  # length, planned duration, speed limit, acceleration limit
    for i in range(1, len(decimated)):
        delta = positions[i] - positions[i - 1]
        length = float(np.linalg.norm(delta))
        v_lim, a_lim = directional_limits(delta / max(length, 1e-12), d.limits)
        planned = decimated[i].time_s - decimated[i - 1].time_s - holds[i - 1]
        legs.append((length, planned, v_lim, a_lim))
    speeds = [0.0] + [min(v, L / max(D, 1e-9)) for L, D, v, _ in legs]  # first guesses
    lands = in_home(wp.positions[-1])
    if lands:
        # The hold at home is counted from the arrival: a follower that arrives early
        # would land before the plan's end; the mission's home hold covers that.
        decimated[-1] = replace(
            decimated[-1], hold_s=decimated[-1].hold_s + plan.scene.mission.home_hold_s
        )
    radii = [r for _, _, r in regions]
    speeds, reached = _calibrate(d.limits, decimated, radii, speeds, legs, wp, lands, launch[2])
    waypoints: list[MissionWaypoint] = []
    for i, w in enumerate(decimated):
        region, margin, radius = regions[i]
        planned = legs[i - 1][1] if i > 0 else 0.0
        late = bool(i > 0 and not reached[i] <= w.time_s + CALIBRATION_TOL_S)
        waypoints.append(MissionWaypoint(w, speeds[i], radius, region, margin, planned, late))
    return DroneMission(
        drone=drone,
        launch_m=launch,
        start_m=start,
        start_velocity_mps=wp.velocities[0],
        start_s=wp.start_time_s,
        end_s=wp.end_time_s,
        takeoff_alt_m=takeoff,
        waypoints=tuple(waypoints),
        lands=lands,
    )


#: Bisection steps of the leg-speed calibration, and the arrival tolerance (s) of a leg
#: on time.
CALIBRATION_STEPS = 20
CALIBRATION_TOL_S = 0.25


def _calibrate(
    limits: Limits,
    points: list[ExportWaypoint],
    radii: list[float],
    speeds: list[float],
    legs: list[tuple[float, float, float, float]],
    wp: Waypoints,
    lands: bool,
    ground_z: float,
) -> tuple[list[float], FloatArray]:
    """Leg speeds with which the follower reaches every waypoint at its planned time.

    Leg by leg, from the follower's state when it leaves the leg's first waypoint (after
    its hold), the leg's speed is found by bisection so that the follower
    (:class:`~stlmission.export.follower.Follower`) reaches the leg's end at its planned
    time; a leg that even the speed limit flies late keeps the limit. A leg's arrival
    depends only on the speeds up to it (the corner speeds do), so one pass suffices.
    Returns the speeds and the arrival times of the whole flight.
    """
    mission = [
        MissionPoint(w.position_m, speeds[i], w.hold_s, radii[i]) for i, w in enumerate(points)
    ]
    follower = Follower(mission, limits, wp.positions[0], lands=lands, land_z_m=ground_z)
    start = [float(x) for x in wp.positions[0]]
    state = FollowerState(wp.start_time_s, start, [float(x) for x in wp.velocities[0]])
    end = wp.end_time_s
    follower.run(state, end, until_index=1)
    for i in range(1, len(points)):
        target = points[i].time_s
        v_lim = legs[i - 1][2]

        def arrival(speed: float, i: int = i) -> float:
            follower.speeds[i] = speed
            follower.update_corners()
            trial = follower.run(state.copy(), end + 10.0, until_reached=i)
            return trial.t if trial.held_since is not None else math.inf

        if arrival(v_lim) >= target:
            speed = v_lim
        else:
            lo, hi = 1e-3, v_lim  # arrival(lo) late (or never), arrival(hi) early
            for _ in range(CALIBRATION_STEPS):
                mid = 0.5 * (lo + hi)
                if arrival(mid) > target:
                    lo = mid
                else:
                    hi = mid
                if hi - lo <= 1e-3 * hi:
                    break
            speed = hi
        follower.speeds[i] = speed
        follower.update_corners()
        follower.run(state, end, until_index=i + 1)
    speeds = list(follower.speeds)
    path = follow(
        [MissionPoint(w.position_m, speeds[i], w.hold_s, radii[i]) for i, w in enumerate(points)],
        wp.positions[0], wp.velocities[0], wp.start_time_s, end, limits,
        lands=lands, land_z_m=ground_z,
    )  # fmt: skip
    return speeds, path.reached_s


def gimbal_pitches_deg(plan: Plan, mission: DroneMission) -> list[float] | None:
    """The plan's gimbal pitch (degrees, negative down) at each waypoint's time, for a
    drone with a planned heading (a camera); ``None`` for one without."""
    drone = plan.drone(mission.drone)
    if drone.heading is None:
        return None
    times = np.array([w.waypoint.time_s for w in mission.waypoints])
    span = (drone.waypoints.start_time_s, drone.waypoints.end_time_s)
    on_plan = drone.waypoints.evaluate(times).p
    pitch = gimbal_pitch(plan.scene, plan.windows, mission.drone, on_plan, times, span)
    return [float(np.degrees(g)) for g in pitch]


def photo_waypoints(plan: Plan, mission: DroneMission) -> list[int]:
    """For each of the drone's photos (:attr:`Plan.photos`, in time order), the index of
    the waypoint that takes it: of the two ends of the mission leg flown at the photo's
    time, the one nearer the photo's planned position."""
    photos = [ph for ph in plan.photos if ph.drone == mission.drone]
    times = np.array([w.waypoint.time_s for w in mission.waypoints])
    positions = np.array([w.position_m for w in mission.waypoints]).reshape(-1, 3)
    out = []
    for ph in photos:
        i = int(np.clip(np.searchsorted(times, ph.time_s, side="right") - 1, 0, len(times) - 1))
        ends = [i, min(i + 1, len(times) - 1)]
        gaps = [float(np.linalg.norm(positions[j] - np.asarray(ph.position_m))) for j in ends]
        out.append(ends[int(np.argmin(gaps))])
    return out
