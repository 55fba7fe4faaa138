"""``stlmission targets``: obstacles, pylon targets and blade scans from the structure.

:func:`extract_scene` analyses the structure (:mod:`stlmission.geometry.structure`),
places the tasks and fits the obstacle boxes around the parts:

* obstacles: :mod:`stlmission.geometry.obstacles` (boxes fitted to slabs of each part,
  sliced more finely until no task region meets one);
* blade scans: :mod:`stlmission.geometry.scans` (a path at the standoff from one side of
  a blade, and the checks of its speed, straightness and clearance);
* pylon targets and the workspace check: this module.

Pylon target ``k``: on the horizontal ray from the tower axis at ``height_m`` above the
tower base, at azimuth ``rotor heading + azimuth_deg``, the point whose distance to the
tower mesh (trimesh proximity) equals ``standoff_m`` (Newton-like radial correction to
1e-6 relative); ``measured_standoff_m`` is its distance to the tower. The other parts
must keep the obstacle margin from the target box and leave the view of the tower free
(:mod:`stlmission.geometry.views`); one nearer than the standoff is a warning.

Every target box and scan region must lie inside the workspace.
"""

from __future__ import annotations

import math

import numpy as np
import trimesh

from stlmission.geometry._common import _box_text, _vec
from stlmission.geometry.obstacles import fit_obstacles
from stlmission.geometry.scans import scan_task
from stlmission.geometry.structure import load_structure
from stlmission.geometry.structure_model import StructureModel
from stlmission.geometry.views import blocked_view, box_clearance, nearest_other_part
from stlmission.kernel.errors import GeometryError, InfeasibleError, MissionError
from stlmission.model.mission import Mission, PylonTarget
from stlmission.model.scene import BladeScanTask, PylonTask, Scene

#: Public names (obstacle fitting is in :mod:`~stlmission.geometry.obstacles`, scan
#: tasks and paths in :mod:`~stlmission.geometry.scans`).
__all__ = [
    "extract_from_model",
    "extract_scene",
    "scan_axis_angles_deg",
]


def extract_scene(mission: Mission) -> Scene:
    """Extract obstacles, pylon targets and blade scans from the mission's structure.

    Raises
    ------
    GeometryError
        The structure mesh cannot be loaded or segmented.
    MissionError
        A standoff not larger than the obstacle margin (plus the target half-size or
        scan tolerance), a target above the tower, a scan of a missing blade or beyond
        its tip, a scan too fast for its dwell, or a blade side that is not linear over
        the scanned span.
    InfeasibleError
        A target box or scan tube that meets an obstacle, or leaves the workspace.
    """
    return extract_from_model(mission, load_structure(mission))


def extract_from_model(mission: Mission, model: StructureModel) -> Scene:
    """:func:`extract_scene` on an already analysed structure."""
    budget = _clearance_budget(mission)
    warnings: list[str] = []
    pylons: tuple[PylonTask, ...] = ()
    if mission.pylon:
        pylons = tuple(
            _pylon_task(mission, model, i, t, warnings) for i, t in enumerate(mission.pylon.targets)
        )
    scans: tuple[BladeScanTask, ...] = ()
    if mission.blades:
        scans = tuple(
            scan_task(mission, model, i, s, warnings) for i, s in enumerate(mission.blades.scans)
        )
    obstacles = fit_obstacles(mission, model, pylons, scans, budget)
    _check_workspace(mission, pylons, scans)
    volume = sum(math.prod(h - lo for lo, h in zip(o.lo, o.hi)) for o in obstacles)
    if model.volume <= 0:
        raise GeometryError("structure: the structure mesh encloses no volume")
    return Scene(
        mission=mission,
        structure=model.source,
        obstacles=obstacles,
        pylons=pylons,
        scans=scans,
        obstacle_volume_ratio=float(volume / model.volume),
        warnings=tuple(warnings),
    )


def scan_axis_angles_deg(scene: Scene) -> dict[str, float]:
    """Angle between each scan line and its blade axis, in degrees (from the taper)."""
    out = {}
    for s in scene.scans:
        span = math.dist(s.axis_start_m, s.axis_end_m)
        out[s.name] = math.degrees(math.atan2(abs(s.radius_end_m - s.radius_start_m), span))
    return out


# --------------------------------------------------------------------------- checks


def _clearance_budget(mission: Mission) -> float:
    """Half the smallest clearance between a task region and an inflated obstacle."""
    margin = mission.safety.obstacle_margin_m
    gaps = []
    if mission.pylon:
        p = mission.pylon
        gap = p.standoff_m - p.half_size_m - margin
        if gap <= 0:
            raise MissionError(
                f"tasks.pylon.standoff_m: expected more than safety.obstacle_margin_m + "
                f"tasks.pylon.half_size_m = {margin + p.half_size_m:g} m, got {p.standoff_m:g} "
                "(the target box would touch the inflated tower)"
            )
        gaps.append(gap)
    if mission.blades:
        b = mission.blades
        gap = b.standoff_m - b.tolerance_m - margin
        if gap <= 0:
            raise MissionError(
                f"tasks.blades.standoff_m: expected more than safety.obstacle_margin_m + "
                f"tasks.blades.tolerance_m = {margin + b.tolerance_m:g} m, got {b.standoff_m:g} "
                "(the scan band would touch the inflated blade)"
            )
        gaps.append(gap)
    return 0.5 * min(gaps)


def _check_workspace(
    mission: Mission, pylons: tuple[PylonTask, ...], scans: tuple[BladeScanTask, ...]
) -> None:
    ws = mission.workspace
    tasks: list[tuple[str, PylonTask | BladeScanTask]] = [
        (f"tasks.pylon.targets[{i}]", t) for i, t in enumerate(pylons)
    ]
    tasks += [(f"tasks.blades.scans[{i}]", s) for i, s in enumerate(scans)]
    for where, task in tasks:
        inside = all(a >= lo - 1e-9 for a, lo in zip(task.lo, ws.lo)) and all(
            b <= hi + 1e-9 for b, hi in zip(task.hi, ws.hi)
        )
        if not inside:
            what = "target box" if isinstance(task, PylonTask) else "scan region"
            raise InfeasibleError(
                f"{where} ({task.name}): the {what} {_box_text(task.lo, task.hi)} is not inside "
                f"the workspace {_box_text(ws.lo, ws.hi)}"
            )


# --------------------------------------------------------------------------- pylon targets


def _pylon_task(
    mission: Mission, model: StructureModel, index: int, target: PylonTarget, warnings: list[str]
) -> PylonTask:
    assert mission.pylon is not None
    tasks = mission.pylon
    tower = model.tower
    where = f"tasks.pylon.targets[{index}]"
    height = tower.top_z - tower.base_z
    if target.height_m >= height:
        raise MissionError(
            f"{where}.height_m: {target.height_m:g} m is not below the tower top "
            f"({height:.4g} m above the tower base)"
        )
    heading = math.atan2(model.rotor_axis[1], model.rotor_axis[0])
    angle = heading + math.radians(target.azimuth_deg)
    u = np.array([math.cos(angle), math.sin(angle), 0.0])
    on_axis = np.array([*tower.axis_xy, tower.base_z + target.height_m])
    query = trimesh.proximity.ProximityQuery(tower.mesh)
    radius = float(np.linalg.norm(tower.mesh.vertices[:, :2] - tower.axis_xy, axis=1).max())
    rho = radius + tasks.standoff_m
    wanted = tasks.standoff_m
    # d(rho) grows with slope ~cos(taper) close to 1, so a radial step of the error
    # converges in a few iterations.
    for _ in range(60):
        centre = on_axis + rho * u
        closest, found, _ = query.on_surface(centre[None, :])
        distance = float(found[0])
        error = wanted - distance
        if abs(error) <= 1e-6 * max(1.0, wanted):
            break
        rho += error
    else:
        raise GeometryError(
            f"{where}: could not place the target at {wanted:g} m from the tower surface"
        )
    surface = closest[0]  # what the camera looks at
    half = tasks.half_size_m
    _check_other_parts(mission, model, f"{where} ({target.name})", centre, half, closest, warnings)
    return PylonTask(
        name=target.name,
        centre_m=_vec(centre),
        lo=_vec(centre - half),
        hi=_vec(centre + half),
        dwell_s=tasks.dwell_s,
        standoff_m=tasks.standoff_m,
        measured_standoff_m=distance,
        surface_m=_vec(surface),
    )


def _check_other_parts(
    mission: Mission,
    model: StructureModel,
    where: str,
    centre: np.ndarray,
    half: float,
    on_tower: np.ndarray,
    warnings: list[str],
) -> None:
    """The target box keeps the obstacle margin from every part but the tower, the view
    of the tower is free, and a part nearer than the standoff is a warning
    (:mod:`stlmission.geometry.views`)."""
    assert mission.pylon is not None
    margin = mission.safety.obstacle_margin_m
    standoff = mission.pylon.standoff_m
    near = box_clearance(model, centre - half, centre + half, "tower", margin)
    if near is None:
        return
    if near.sampled_m <= 0:
        raise InfeasibleError(
            f"{where}: the target box reaches into the {near.part}; move the target"
        )
    if near.lower_m < margin:
        raise InfeasibleError(
            f"{where}: the target box comes within {max(near.lower_m, 0.0):.3g} m of the "
            f"{near.part}, closer than safety.obstacle_margin_m = {margin:g} m by "
            f"{margin - near.lower_m:.3g} m (the standoff is to the tower); move the target"
        )
    blocked = blocked_view(model, centre[None, :], on_tower, "tower")
    if blocked is not None:
        raise InfeasibleError(
            f"{where}: the line of sight from the target to the tower passes through the "
            f"{blocked[0]} {blocked[2]:.3g} m from the target; move the target"
        )
    at_centre = nearest_other_part(model, centre[None, :], 0.0, "tower")
    if at_centre is not None and at_centre.sampled_m < standoff:
        warnings.append(
            f"{where}: the {at_centre.part} is {at_centre.sampled_m:.3g} m from the target, "
            f"nearer than its standoff {standoff:g} m to the tower; it keeps "
            f"safety.obstacle_margin_m = {margin:g} m (the box is at least "
            f"{near.lower_m:.3g} m from it) and the view of the tower"
        )
