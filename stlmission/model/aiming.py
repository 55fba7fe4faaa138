"""Where the camera must look: each task's aim path and the gimbal pitch.

The aim paths are regions of the mission formula (``<task>_aim``, used by the pointing
clauses' ``aim`` predicates, :func:`stlmission.spec.with_pointing`) and the gimbal pitch
is what those predicates are evaluated with, so both are part of the specification.
Scenes, tasks and windows are read by their attributes
(:class:`~stlmission.model.scene.Scene`, :class:`~stlmission.model.plan.TaskWindow`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import SpecError
from stlmission.maths.stl import Aim, Always, Formula, Interval, Path
from stlmission.maths.stl.exact import path_offset

#: Half-length (in pylon half-sizes) of a pylon's vertical aim line; beyond, it clamps.
_PYLON_AIM_HALF_LENGTHS = 20.0


def aim_path_name(task: str) -> str:
    """The region name of a task's aim path."""
    return f"{task}_aim"


def pylon_aim_path(task: Any) -> Path:
    """The vertical line through the tower surface point of a pylon target."""
    if task.surface_m is None:
        raise SpecError(
            f"pylon target {task.name} has no surface_m (a targets file before 1.3): "
            "re-run targets to plan its camera"
        )
    x, y, z = task.surface_m
    reach = _PYLON_AIM_HALF_LENGTHS * max(task.hi[2] - task.lo[2], 1e-3)
    return Path(
        (x, y, 0.0),
        (0.0, 0.0, 1.0),
        (z - reach, z + reach),
        ((x, y, z - reach), (x, y, z + reach)),
    )


def scan_aim_path(scan: Any) -> Path:
    """The scan path moved back by the standoff along the side's normal."""
    path = scan.path()
    back = scan.standoff_m * np.asarray(scan.side_normal, dtype=float)
    points = tuple(tuple(float(c) for c in np.asarray(p) - back) for p in path.points)
    # v ⊥ the span direction: moving along it keeps every point's span coordinate.
    return Path(path.origin, path.direction, path.spans, points)  # type: ignore[arg-type]


def aim_paths(scene: Any) -> dict[str, Path]:
    r"""Every task's aim path, by region name (a mission without a camera has none).

    The aim path gives the inspected surface point for the drone's own position, as a
    scan's tube does: for a blade scan, the scan path's point at the drone's span
    station moved back by the standoff along the side's outward normal,
    :math:`A(\sigma) = P(\sigma) - \Gamma v` (the point of the side the standoff
    faces); for a pylon target, the tower's surface point nearest the target centre
    (``PylonTask.surface_m``, measured on the mesh) at the drone's own height, a
    vertical line (the drone looks level at the tower wherever it is in its box).
    """
    if not scene.mission.has_camera:
        return {}
    # A pylon target an event added has no surface point: a replan plans no camera.
    out = {
        aim_path_name(t.name): pylon_aim_path(t) for t in scene.pylons if t.surface_m is not None
    }
    out.update({aim_path_name(s.name): scan_aim_path(s) for s in scene.scans})
    return out


def aim_vectors(p: FloatArray, path: Path) -> FloatArray:
    """``w = A(σ(p)) − p`` for positions (n, 3)."""
    result: FloatArray = -path_offset(np.asarray(p, dtype=float), path)
    return result


def geometric_pitch(w: FloatArray, pitch_range: tuple[float, float]) -> FloatArray:
    """The gimbal pitch (rad) that levels the optical axis on ``w``, within its range."""
    horizontal = np.hypot(w[:, 0], w[:, 1])
    result: FloatArray = np.clip(np.arctan2(w[:, 2], horizontal), *pitch_range)
    return result


def drone_windows(windows: Iterable[Any], drone: str) -> list[Any]:
    """The task windows of ``drone`` in time order."""
    return sorted((w for w in windows if w.drone == drone), key=lambda w: w.start_s)


def gimbal_pitch(
    scene: Any,
    windows: Iterable[Any],
    drone: str,
    positions: FloatArray,
    times: FloatArray,
    span: tuple[float, float],
) -> FloatArray:
    r"""The gimbal pitch (rad) of ``drone`` at ``times`` (positions (n, 3) at those times;
    ``span`` is the drone's (start, end) time).

    With :math:`w = a - p` (:func:`aim_vectors`) the pitch follows from the geometry,
    :math:`\theta = \operatorname{clip}(\operatorname{atan2}(w_z, \lVert w_{xy}\rVert),
    \theta_{min}, \theta_{max})`, during the drone's task windows; between them it moves
    linearly from one window's last pitch to the next one's first (from and to level at
    the drone's start and end).
    """
    camera = scene.mission.camera_of(drone)
    t = np.asarray(times, dtype=float)
    if camera is None:
        return np.zeros_like(t)
    paths = aim_paths(scene)
    dwell = {task.name: task.dwell_s for task in (*scene.pylons, *scene.scans)}
    limits = camera.pitch_range_rad
    level = float(np.clip(0.0, *limits))
    pitch = np.full(t.shape, np.nan)
    knots_t, knots_v = [span[0]], [level]
    for w in drone_windows(windows, drone):
        end = w.start_s + dwell[w.task]
        inside = (t >= w.start_s - 1e-9) & (t <= end + 1e-9)
        if not inside.any():
            continue
        theta = geometric_pitch(
            aim_vectors(positions[inside], paths[aim_path_name(w.task)]), limits
        )
        pitch[inside] = theta
        knots_t += [float(t[inside][0]), float(t[inside][-1])]
        knots_v += [float(theta[0]), float(theta[-1])]
    knots_t.append(max(span[1], knots_t[-1]))
    knots_v.append(level)
    free = np.isnan(pitch)
    pitch[free] = np.interp(t[free], knots_t, knots_v)
    return pitch


def pitch_rate_bounds(
    scene: Any,
    windows: Iterable[Any],
    drone: str,
    times: FloatArray,
    positions: FloatArray,
    speeds: FloatArray,
) -> FloatArray:
    r"""A bound of :math:`|\dot\theta|` (rad/s) of :func:`gimbal_pitch` on each sample cell
    :math:`[t_i, t_{i+1}]` (``times`` (n,), ``positions`` (n, 3) at them, ``speeds`` (n − 1,)
    bounds of the drone's speed on each cell).

    Inside a task window the pitch is the (clipped) elevation of :math:`w = A(\sigma(p)) -
    p`, which turns no faster than the direction of w: :math:`|\dot\theta| \le
    \lVert\dot w\rVert / \lVert w\rVert \le g S / w_{min}`, with g the Lipschitz constant
    of w in p (:attr:`~stlmission.maths.stl.environment.Path.offset_lipschitz`), S the
    cell's speed bound and
    :math:`w_{min} = \min(\lVert w_i\rVert, \lVert w_{i+1}\rVert) - g S \Delta t/2`
    (``inf`` if that is not > 0). Outside the windows (where no pointing clause looks)
    the bound is ``inf``.
    """
    t = np.asarray(times, dtype=float)
    bound = np.full(t.size - 1, np.inf)
    paths = aim_paths(scene)
    dwell = {task.name: task.dwell_s for task in (*scene.pylons, *scene.scans)}
    dt = np.diff(t)
    for w in drone_windows(windows, drone):
        end = w.start_s + dwell[w.task]
        cells = np.flatnonzero((t[:-1] >= w.start_s - 1e-9) & (t[1:] <= end + 1e-9))
        if not cells.size:
            continue
        path = paths[aim_path_name(w.task)]
        g = path.offset_lipschitz
        reach = np.linalg.norm(aim_vectors(positions, path), axis=1)
        s = speeds[cells]
        near = np.minimum(reach[cells], reach[cells + 1]) - g * s * dt[cells] / 2.0
        bound[cells] = np.where(near > 0, g * s / np.maximum(near, 1e-300), np.inf)
    return bound


def pointing_formulas(
    scene: Any, windows: Iterable[Any], start_time_s: float = 0.0
) -> list[tuple[Any, Formula]]:
    r"""Each task window of a camera mission (in time order) with its pointing formula
    :math:`\square_{[t_q, t_q + T_q]} \mathrm{aim}(d, A_q, r_q)`
    (:func:`stlmission.spec.with_pointing`)."""
    m = scene.mission
    if not m.has_camera:
        return []
    for t in scene.pylons:
        pylon_aim_path(t)  # refuses a target without its surface point, naming it
    dwell = {t.name: t.dwell_s for t in (*scene.pylons, *scene.scans)}
    out: list[tuple[Any, Formula]] = []
    for w in sorted(windows, key=lambda w: (w.start_s, w.task)):
        imaging = m.imaging_of(w.task)  # a camera mission has every task's (checked on reading)
        start = max(0.0, w.start_s - start_time_s)
        aim = Aim(w.drone, aim_path_name(w.task), imaging.pointing_tolerance_m)
        out.append((w, Always(Interval(start, start + dwell[w.task]), aim)))
    return out


def camera_headings(
    scene: Any,
    windows: Iterable[Any],
    trajectories: Mapping[str, Any],
    samples: Mapping[str, Any],
    headings: Mapping[str, Any],
) -> dict[str, FloatArray]:
    """The trace headings (n, 2) = (planned yaw, :func:`gimbal_pitch`) of the drones in
    ``headings`` at their ``samples`` (:class:`~stlmission.maths.dynamics.Samples`)."""
    if headings and scene is None:
        raise ValueError("Expected the scene with the headings.")
    windows = tuple(windows)
    out = {}
    for name, h in headings.items():
        s, w = samples[name], trajectories[name]
        pitch = gimbal_pitch(scene, windows, name, s.p, s.t, (w.start_time_s, w.end_time_s))
        out[name] = np.column_stack([h.evaluate(s.t).yaw, pitch])
    return out
