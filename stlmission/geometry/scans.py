"""Blade scans: the scan path at the standoff from one side of a blade, and its task.

Blade scan: with the blade axis ``A(s) = root + s·b`` and the side's outward normal
``v`` (:func:`stlmission.geometry.turbine.side_normal`), the half-extent ``r(s)`` is the
largest ``(x − A(s))·v`` over the blade's section at span s, measured on the mesh. The
scan line runs from ``A(s0) + (r(s0) + standoff)·v`` to ``A(s1) + (r(s1) + standoff)·v``
(``s0, s1 = span_start_m, span_end_m``): parallel to the side's surface line, at the
standoff from it, and within ``atan(|r1 − r0|/(s1 − s0))`` of the axis direction (see
:func:`~stlmission.geometry.extract.scan_axis_angles_deg`). The frustum model of the
specification assumes ``r`` is linear over the span, so ``r`` is also measured at 9
interior stations and a deviation above a quarter of ``tolerance_m`` (e.g. a span across
the max-chord station) is a :class:`MissionError` naming ``tasks.blades.span_start_m``;
the scan is not split, because task names and counts are part of the mission. The region
box is the bounding box of the scan line inflated by the tolerance. For an inclined line
that box overlaps the blade's own obstacle boxes, so the obstacle check of a scan is that
the tube of radius ``tolerance_m`` around the scan line misses every obstacle box.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.camera.photos import overlap_speed_mps
from stlmission.geometry._common import _vec
from stlmission.geometry.proximity import surface_distance
from stlmission.geometry.structure_model import BladeGeometry, StructureModel
from stlmission.geometry.turbine import side_normal
from stlmission.geometry.views import blocked_view, nearest_other_part, path_samples
from stlmission.kernel.errors import GeometryError, InfeasibleError, MissionError
from stlmission.model.mission import BladeScan, Mission
from stlmission.model.scene import BladeScanTask

#: At most this many scan path stations per span window (plus the two beyond its ends).
PATH_MAX_STATIONS = 40


#: Sections already cut, per mesh (by identity; a structure's meshes are not changed
#: once built): ``{id: (weak reference, {(direction, origin) bytes: segments})}``. The
#: sides of one blade are scanned at the same span stations, so each section is cut once.
_SECTIONS: dict[int, tuple[weakref.ref[trimesh.Trimesh], dict[bytes, np.ndarray]]] = {}


def _section(mesh: trimesh.Trimesh, direction: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """The segments of ``mesh`` cut by the plane through ``origin`` normal to
    ``direction`` (cached per mesh; the same array as a fresh cut)."""
    from trimesh.intersections import mesh_plane

    entry = _SECTIONS.get(id(mesh))
    if entry is None or entry[0]() is not mesh:
        for gone in [k for k, (ref, _) in _SECTIONS.items() if ref() is None]:
            del _SECTIONS[gone]  # meshes gone: drop their sections
        entry = (weakref.ref(mesh), {})
        _SECTIONS[id(mesh)] = entry
    cache = entry[1]
    key = np.concatenate([direction, origin]).astype(float).tobytes()
    if key not in cache:
        cache[key] = mesh_plane(mesh, direction, origin)
    return cache[key]


def _check_other_parts(
    mission: Mission,
    model: StructureModel,
    where: str,
    blade: BladeGeometry,
    path: ScanPath,
    inside: list[np.ndarray],
    warnings: list[str],
) -> None:
    """The scan tube keeps the obstacle margin from every other part, the view of the
    blade from the path is free, and a part nearer than the standoff is a warning
    (:mod:`stlmission.geometry.views`)."""
    assert mission.blades is not None
    tasks = mission.blades
    tol, standoff = tasks.tolerance_m, tasks.standoff_m
    margin = mission.safety.obstacle_margin_m
    own = f"blade_{blade.number}"
    points, slack = path_samples(path.points, 0.25 * tol)
    near = nearest_other_part(model, points, slack, own)
    if near is None:
        return
    clearance = near.lower_m - tol
    if clearance < margin:
        span = float((np.asarray(near.point) - blade.root) @ blade.direction)
        raise InfeasibleError(
            f"{where}: the scan tube (tolerance_m = {tol:g} m around the path) comes within "
            f"{max(clearance, 0.0):.3g} m of the {near.part} at span {span:.3g} m of {own}, "
            f"closer than safety.obstacle_margin_m = {margin:g} m by "
            f"{margin - clearance:.3g} m (the standoff is to {own})"
        )
    stations = np.array(inside) if inside else path.points
    on_blade = trimesh.proximity.closest_point(blade.mesh, stations)[0]
    blocked = blocked_view(model, stations, on_blade, own)
    if blocked is not None:
        span = float((stations[blocked[1]] - blade.root) @ blade.direction)
        raise InfeasibleError(
            f"{where}: the line of sight from the scan path to {own} passes through the "
            f"{blocked[0]} at span {span:.3g} m"
        )
    if near.sampled_m < standoff - tol:
        warnings.append(
            f"{where}: the scan path passes {near.sampled_m:.3g} m from the {near.part}, "
            f"nearer than its standoff {standoff:g} m to {own}; the tube keeps "
            f"safety.obstacle_margin_m = {margin:g} m (at least {clearance:.3g} m) and the "
            f"view of {own}"
        )


def half_extent(blade: BladeGeometry, span_m: float, normal: np.ndarray) -> float:
    """Largest ``(x − A(s))·normal`` over the blade's section at span ``s``."""
    eps = 1e-6 * blade.length
    span = min(max(span_m, eps), blade.length - eps)
    origin = blade.root + span * blade.direction
    segments = _section(blade.mesh, blade.direction, origin)
    if len(segments) == 0:
        raise GeometryError(
            f"blade {blade.number}: no section of the mesh at span {span_m:g} m "
            "(the blade is not a closed surface there)"
        )
    return float(((segments.reshape(-1, 3) - origin) @ normal).max())


def scan_task(
    mission: Mission, model: StructureModel, index: int, scan: BladeScan, warnings: list[str]
) -> BladeScanTask:
    """The task of scan ``index`` of the mission, checked for speed, straightness,
    clearance to the other parts and their view (see the module docstring); a part
    nearer than the standoff that keeps both is appended to ``warnings``."""
    assert mission.blades is not None
    tasks = mission.blades
    where = f"tasks.blades.scans[{index}]"
    if scan.blade > len(model.blades):
        raise MissionError(
            f"{where}.blade: blade {scan.blade} does not exist (the structure has "
            f"{len(model.blades)} blades)"
        )
    blade = model.blades[scan.blade - 1]
    s0, s1 = tasks.span_start_m, tasks.span_end_m
    if s1 > blade.length * (1 + 1e-9):
        raise MissionError(
            f"tasks.blades.span_end_m: {s1:g} m is beyond the tip of blade {blade.number} "
            f"({blade.length:.4g} m from its root)"
        )
    v = side_normal(model.rotor_axis, blade.direction, scan.side, model.rotation)
    r0, r1 = half_extent(blade, s0, v), half_extent(blade, s1, v)
    a0 = blade.root + s0 * blade.direction
    a1 = blade.root + s1 * blade.direction
    path = scan_path(blade, v, s0, s1, tasks.standoff_m, tasks.tolerance_m)
    if path.deviation_m > 0.5 * tasks.tolerance_m:
        raise MissionError(
            f"tasks.blades.tolerance_m: the {scan.side} side of blade {blade.number} bends "
            f"too sharply for a tolerance of {tasks.tolerance_m:g} m: its scan path strays "
            f"{path.deviation_m:.3g} m from the standoff between span stations (expected at "
            "most half the tolerance)"
        )
    p0, p1 = path.at(s0), path.at(s1)
    length = path.length_between(s0, s1)
    speed = length / tasks.dwell_s
    limit, bound = scan_speed_limit(mission)
    if speed > limit:
        raise MissionError(
            f"tasks.blades.dwell_s: scan {scan.name} is {length:.4g} m long; sweeping it in "
            f"dwell_s = {tasks.dwell_s:g} s needs {speed:.3g} m/s > {bound} "
            f"(expected dwell_s >= {length / limit:.4g})"
        )
    tol = tasks.tolerance_m
    inside = [p for s, p in zip(path.spans, path.points) if s0 <= s <= s1]
    mid = path.at(0.5 * (s0 + s1))
    measured = float(surface_distance(blade.mesh, mid[None, :])[0])
    _check_other_parts(mission, model, f"{where} ({scan.name})", blade, path, inside, warnings)
    box_points = np.array([p0, p1, *inside])
    return BladeScanTask(
        name=scan.name,
        blade=blade.number,
        side=scan.side,
        start_m=_vec(p0),
        end_m=_vec(p1),
        axis_start_m=_vec(a0),
        axis_end_m=_vec(a1),
        radius_start_m=r0,
        radius_end_m=r1,
        side_normal=_vec(v),
        lo=_vec(box_points.min(axis=0) - tol),
        hi=_vec(box_points.max(axis=0) + tol),
        dwell_s=tasks.dwell_s,
        standoff_m=tasks.standoff_m,
        tolerance_m=tol,
        max_scan_speed_mps=limit,
        measured_standoff_m=measured,
        path_spans_m=tuple(float(s) for s in path.spans),
        path_m=tuple(_vec(p) for p in path.points),
        span_origin_m=_vec(blade.root),
        span_direction=_vec(blade.direction),
        span_start_m=float(s0),
        span_end_m=float(s1),
        tube_radius_m=float(tol - path.deviation_m),
    )


def scan_speed_limit(mission: Mission) -> tuple[float, str]:
    """The blade scans' speed bound and what sets it: ``max_scan_speed_mps``, or, when
    lower, the speed at which the cameras still meet the forward overlap at their
    fastest trigger interval (:func:`stlmission.camera.photos.overlap_speed_mps`)."""
    assert mission.blades is not None
    tasks = mission.blades
    stated = f"max_scan_speed_mps = {tasks.max_scan_speed_mps:g}"
    camera = overlap_speed_mps(mission, tasks.standoff_m, tasks.tolerance_m)
    if camera is None or camera >= tasks.max_scan_speed_mps:
        return tasks.max_scan_speed_mps, stated
    overlap = tasks.imaging.forward_overlap if tasks.imaging else 0.0
    return camera, (
        f"{camera:.3g} m/s, the fastest speed at which the camera meets forward_overlap = "
        f"{overlap:g} at its fastest trigger interval (below {stated})"
    )


@dataclass(frozen=True, eq=False)
class ScanPath:
    """Points ``points[j]`` at the standoff from one side of a blade at span coordinate
    ``spans[j]``, linear in the span in between; ``deviation_m`` is the largest
    difference from the standoff of the blade distance measured on the path (at the
    stations and at the quarter points between them)."""

    spans: np.ndarray
    points: np.ndarray
    deviation_m: float

    def at(self, span: float) -> np.ndarray:
        return np.array([np.interp(span, self.spans, self.points[:, j]) for j in range(3)])

    def midpoints(self) -> np.ndarray:
        return 0.5 * (self.points[1:] + self.points[:-1])

    def length_between(self, s0: float, s1: float) -> float:
        inner = [p for s, p in zip(self.spans, self.points) if s0 < s < s1]
        pts = np.array([self.at(s0), *inner, self.at(s1)])
        return float(np.linalg.norm(np.diff(pts, axis=0), axis=1).sum())


def scan_path(
    blade: BladeGeometry,
    normal: np.ndarray,
    s0: float,
    s1: float,
    standoff: float,
    tolerance: float,
) -> ScanPath:
    """The scan path of one blade side over the span window ``[s0, s1]``.

    Stations every ``max(tolerance, (s1 − s0)/PATH_MAX_STATIONS)`` metres of span over
    ``[s0 − tolerance, s1 + tolerance]`` (clipped to the blade), so that the tube around
    the path reaches past both ends of the window. At each station σ the point is
    ``A(σ) + (r(σ) + standoff)·v`` (``r`` the side's half-extent on the section, so the
    point faces the side's extreme surface line whatever the twist and pre-bend), then
    moved along ``v`` until its distance to the blade mesh is the standoff (a few
    fixed-point steps, to 1e-6 relative). Moving along ``v ⊥ b`` keeps its span
    coordinate σ.
    """
    eps = 1e-3 * blade.length
    lo = max(s0 - tolerance, eps)
    hi = min(s1 + tolerance, blade.length - eps)
    step = max(tolerance, (s1 - s0) / PATH_MAX_STATIONS)
    count = max(2, math.ceil((hi - lo) / step - 1e-9) + 1)
    spans = np.unique(np.concatenate([np.linspace(lo, hi, count), [s0, s1]]))
    points = np.array(
        [
            blade.root
            + s * blade.direction
            + (half_extent(blade, float(s), normal) + standoff) * normal
            for s in spans
        ]
    )
    final = None  # the distances at the final points, when the loop measured them
    for _ in range(20):
        distance = surface_distance(blade.mesh, points)
        error = standoff - distance
        if np.abs(error).max() <= 1e-6 * standoff:
            final = distance
            break
        points = points + error[:, None] * normal
    # Between stations, at the quarter points of every piece.
    w = np.array([0.25, 0.5, 0.75])[None, :, None]
    inner = (points[:-1, None] * (1 - w) + points[1:, None] * w).reshape(-1, 3)
    between = surface_distance(blade.mesh, inner)
    if final is None:
        final = surface_distance(blade.mesh, points)
    deviation = float(max(np.abs(between - standoff).max(), np.abs(final - standoff).max()))
    return ScanPath(spans, points, deviation)
