r"""Photo triggers: when and where every photo of a camera mission is taken.

A blade scan triggers by distance along the span: a photo at the window's start, then
one each time the drone's span coordinate has advanced by

.. math::

    \Delta s = (1 - \text{overlap}) \, L, \qquad
    L = 2\,(\Gamma - \varepsilon)\min(\tan\tfrac{\mathrm{fov}_h}{2}, \tan\tfrac{\mathrm{fov}_v}{2}),

the shorter side of the footprint at the closest range the tube allows (standoff Γ less
the tolerance ε), whatever the image's orientation on the blade: a conservative
footprint, so successive photos overlap by at least the required fraction along the
track; and a last photo at the window's end. No two photos are closer than the camera's
``min_trigger_interval_s``: a trigger that comes sooner waits. Covering :math:`\Delta s`
in that interval bounds the scan speed, :math:`v \le \Delta s / \tau_{min}`
(:func:`overlap_speed_mps`); extraction (``stlmission targets``) tightens each scan's
speed bound ``max_scan_speed_mps`` to it when it is lower, and refuses, with the numbers,
a scan whose sweep cannot be done at the tightened speed within its dwell.

A pylon target is photographed at the start, the middle and the end of its dwell (the
middle only when the dwell is shorter than two trigger intervals).

Each photo's pose is the plan's: position, planned yaw and gimbal pitch
(:func:`stlmission.model.aiming.gimbal_pitch`). ``plan.json`` lists them under
``photos``; :func:`plan_photos` computes them for any trajectories and headings.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from stlmission.kernel._types import FloatArray, Vec3
from stlmission.maths.dynamics import rate_times
from stlmission.model.aiming import drone_windows, gimbal_pitch
from stlmission.model.camera import Photo

#: Rate (Hz) at which a sweep's span coordinate is followed to place the triggers.
TRIGGER_RATE_HZ = 200.0


def footprint_short_side_m(camera: Any, distance_m: float) -> float:
    """The shorter side (m) of the footprint at ``distance_m`` on a surface facing the camera."""
    return 2.0 * distance_m * min(camera.half_fov_tan)


def trigger_spacing_m(camera: Any, imaging: Any, scan: Any) -> float:
    """Δs of the module docstring for one camera and one scan."""
    closest = scan.standoff_m - scan.tolerance_m
    return (1.0 - imaging.forward_overlap) * footprint_short_side_m(camera, closest)


def overlap_speed_mps(mission: Any, standoff_m: float, tolerance_m: float) -> float | None:
    """The fastest scan speed at which every drone's camera meets the blades' forward
    overlap at its fastest trigger interval (``None`` without a camera)."""
    if not mission.has_camera or mission.blades is None or mission.blades.imaging is None:
        return None
    imaging = mission.blades.imaging
    closest = standoff_m - tolerance_m
    speeds = []
    for d in mission.fleet:
        camera = mission.camera_of(d.name)
        spacing = (1.0 - imaging.forward_overlap) * footprint_short_side_m(camera, closest)
        speeds.append(spacing / camera.min_trigger_interval_s)
    return min(speeds)


def _vec(p: FloatArray) -> Vec3:
    return (float(p[0]), float(p[1]), float(p[2]))


def _scan_times(scan: Any, camera: Any, imaging: Any, waypoints: Any, w: Any) -> list[float]:
    """Trigger times of one sweep (module docstring)."""
    end = w.start_s + scan.dwell_s
    t = rate_times(w.start_s, end, TRIGGER_RATE_HZ, through_end=True)
    p = waypoints.evaluate(t).p
    path = scan.path()
    sigma = (p - np.asarray(path.origin)) @ np.asarray(path.direction)
    progress = np.abs(sigma - sigma[0])
    spacing = trigger_spacing_m(camera, imaging, scan)
    gap = camera.min_trigger_interval_s
    times = [float(t[0])]
    mark = spacing
    for k in range(1, t.size):
        if progress[k] < mark or t[k] < times[-1] + gap - 1e-9:
            continue
        # Where the advance crossed the mark (linear between the samples), or, if the
        # trigger interval held it back, the first time the camera is ready.
        lo, hi = progress[k - 1], progress[k]
        crossing = t[k - 1] + (t[k] - t[k - 1]) * (mark - lo) / (hi - lo) if hi > lo else t[k]
        times.append(float(max(crossing, times[-1] + gap, t[k - 1])))
        mark = float(np.interp(times[-1], t, progress)) + spacing
    if end - times[-1] >= gap - 1e-9:
        times.append(float(end))
    return times


def _pylon_times(task: Any, camera: Any, w: Any) -> list[float]:
    start, dwell = w.start_s, task.dwell_s
    if dwell >= 2 * camera.min_trigger_interval_s:
        return [start, start + dwell / 2, start + dwell]
    return [start + dwell / 2]


def plan_photos(
    scene: Any,
    windows: Iterable[Any],
    trajectories: Mapping[str, Any],
    headings: Mapping[str, Any],
) -> tuple[Photo, ...]:
    """Every photo of the drones in ``headings`` (:class:`~stlmission.maths.dynamics.Heading`)
    flying ``trajectories`` (:class:`~stlmission.maths.dynamics.Waypoints`), in time order per
    drone, drones in fleet order."""
    mission = scene.mission
    windows = tuple(windows)
    scans = {s.name: s for s in scene.scans}
    pylons = {t.name: t for t in scene.pylons}
    out: list[Photo] = []
    for d in mission.fleet:
        if d.name not in headings:
            continue
        camera = mission.camera_of(d.name)
        waypoints, heading = trajectories[d.name], headings[d.name]
        for w in drone_windows(windows, d.name):
            imaging = mission.imaging_of(w.task)
            if w.task in scans:
                times = _scan_times(scans[w.task], camera, imaging, waypoints, w)
            else:
                times = _pylon_times(pylons[w.task], camera, w)
            t = np.asarray(times)
            p = waypoints.evaluate(t).p
            yaw = heading.evaluate(t).yaw
            span = (waypoints.start_time_s, waypoints.end_time_s)
            pitch = gimbal_pitch(scene, windows, d.name, p, t, span)
            out += [
                Photo(d.name, w.task, float(ti), _vec(pi), float(yi), float(gi))
                for ti, pi, yi, gi in zip(t, p, yaw, pitch)
            ]
    return tuple(out)


def yaw_of_quaternions(q: FloatArray) -> FloatArray:
    """Heading (rad, about +z from +x) of the body x axis for quaternions [x, y, z, w]
    (rotorpy's order), unwrapped along the sequence."""
    x, y, z, w = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    yaw = np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y**2 + z**2))
    return np.asarray(np.unwrap(yaw), dtype=float)


def flown_photos(plan: Any, flights: Iterable[Any]) -> tuple[Photo, ...]:
    """The plan's photos taken on flown states instead (``flights``: objects with
    ``name``, sample times ``t``, positions ``p`` and attitudes ``q``, as
    :class:`~stlmission.fly.flight.DroneFlight`): at each photo's time, the flown
    position, the body's flown yaw (the camera turns with the body) and the gimbal pitch
    aimed from the flown position."""
    by_name = {f.name: f for f in flights}
    out = []
    for photo in plan.photos:
        f = by_name.get(photo.drone)
        if f is None:
            continue
        t = np.array([photo.time_s])
        p = np.array([[np.interp(photo.time_s, f.t, f.p[:, j]) for j in range(3)]])
        yaw = float(np.interp(photo.time_s, f.t, yaw_of_quaternions(f.q)))
        w = plan.drone(photo.drone).waypoints
        span = (w.start_time_s, w.end_time_s)
        pitch = float(gimbal_pitch(plan.scene, plan.windows, photo.drone, p, t, span)[0])
        out.append(Photo(photo.drone, photo.task, photo.time_s, _vec(p[0]), yaw, pitch))
    return tuple(out)
