"""Decimation: the waypoints of a drone's trajectory that a waypoint mission needs
(:func:`decimate`), used by the waypoint-mission exports.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.export.csv import sample_times
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import InputError
from stlmission.maths.dynamics import Grid
from stlmission.model.plan import DronePlan, Plan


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


#: The time scale of the space-time simplification (s): see :func:`decimate`.
TIME_TOLERANCE_S = 1.0

#: Samples per segment of the dense path the decimation simplifies: the primitive is a
#: quintic, well resolved at this density.
DENSE_PER_SEGMENT = 20


def _dense_grid(drone: DronePlan) -> Grid:
    return Grid(drone.waypoints.segment_time_s, DENSE_PER_SEGMENT)


def decimate(plan: Plan, drone_name: str, tolerance_m: float = 0.1) -> tuple[ExportWaypoint, ...]:
    r"""The waypoints of ``drone_name``'s trajectory that a waypoint mission needs.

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
       with ``tolerance_m`` in space-time, on the points :math:`(x, y, z, c\,t)` with
       :math:`c` = ``tolerance_m`` / :data:`TIME_TOLERANCE_S`: a point is kept where the
       path leaves the straight leg by more than the tolerance, so the flown polyline
       never strays further than ``tolerance_m`` from the planned path (clearances
       shrink by at most that), or where the plan's progress along the leg departs from
       a uniform motion by more than about :data:`TIME_TOLERANCE_S` (a hover, a wait,
       an acceleration), so each leg's planned time says how to fly it.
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
        clock = (tolerance_m / TIME_TOLERANCE_S) * (ts - t0)
        for k in simplify_path(np.column_stack([pts, clock]), tolerance_m)[1:-1]:
            emit(float(ts[k]), ("transit",))
    return tuple(out)
