"""``stlmission targets``: obstacles, pylon targets and blade scans from the structure.

Obstacles
---------
Each part is covered by axis-aligned boxes fitted to slabs of the part: the tower in
slabs along z, each blade in slabs along its axis (an inclined blade gets a staircase),
the nacelle, hub and any other part by one box each. The box of a slab ``a <= t <= b``
(``t`` the coordinate along the slicing direction) is the exact bounding box of the
part's surface inside the slab: the vertices in the slab and the points where edges
cross its two planes. The interior of a closed part in the slab is enclosed by that
surface, so the boxes over-approximate the part (checked on every vertex), and are then
inflated by ``safety.obstacle_margin_m``.

Slab count. For a slab of length ℓ along a unit axis d, the box corners stick out from
the axis line by up to ℓ·f(d) beyond the part's own section, where

    f(d) = ½·sqrt(1 − m²),   m = min(1, |1 − 2d_x²|, |1 − 2d_y²|, |1 − 2d_z²|)

(0 for an axis-aligned part, 0.43 for a blade 30° off horizontal). The initial slab
length is ``min(part length, 8·mean radius, p/f(d))`` with ``p`` half the smallest
clearance a task allows (``standoff − half_size − margin`` for pylon targets,
``standoff − tolerance − margin`` for scans), at most 24 slabs; a part whose boxes
still conflict with a task is re-sliced twice as finely, up to 64 slabs, before the
conflict is reported. ``obstacle_volume_ratio`` is the sum of the (inflated) box
volumes over the structure volume; overlapping boxes are summed, not merged.

Tasks
-----
Pylon target ``k``: on the horizontal ray from the tower axis at ``height_m`` above the
tower base, at azimuth ``rotor heading + azimuth_deg``, the point whose distance to the
tower mesh (trimesh proximity) equals ``standoff_m`` (Newton-like radial correction to
1e-6 relative); ``measured_standoff_m`` is its distance to the whole structure.

Blade scan: with the blade axis ``A(s) = root + s·b`` and the side's outward normal
``v`` (:func:`stlmission.geometry.turbine.side_normal`), the half-extent ``r(s)`` is the
largest ``(x − A(s))·v`` over the blade's section at span s, measured on the mesh. The
scan line runs from ``A(s0) + (r(s0) + standoff)·v`` to ``A(s1) + (r(s1) + standoff)·v``
(``s0, s1 = span_start_m, span_end_m``): parallel to the side's surface line, at the
standoff from it, and within ``atan(|r1 − r0|/(s1 − s0))`` of the axis direction (see
:func:`scan_axis_angles_deg`). The frustum model of the specification assumes ``r`` is
linear over the span, so ``r`` is also measured at 9 interior stations and a deviation
above a quarter of ``tolerance_m`` (e.g. a span across the max-chord station) is a
:class:`MissionError` naming ``tasks.blades.span_start_m``; the scan is not split,
because task names and counts are part of the mission. The region box is the bounding
box of the scan line inflated by the tolerance. For an inclined line that box overlaps
the blade's own obstacle boxes, so the obstacle check of a scan is that the tube of
radius ``tolerance_m`` around the scan line misses every obstacle box.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.errors import GeometryError, InfeasibleError, MissionError
from stlmission.geometry.structure import BladeGeometry, StructureModel, load_structure
from stlmission.geometry.turbine import side_normal
from stlmission.mission import BladeScan, Mission, PylonTarget
from stlmission.scene import BladeScanTask, Obstacle, PylonTask, Scene

INITIAL_MAX_SLABS = 24
MAX_SLABS = 64
#: At most this many scan path stations per span window (plus the two beyond its ends).
PATH_MAX_STATIONS = 40


def _vec(a: np.ndarray) -> tuple[float, float, float]:
    return (float(a[0]), float(a[1]), float(a[2]))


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
    whole = trimesh.proximity.ProximityQuery(model.mesh)
    pylons: tuple[PylonTask, ...] = ()
    if mission.pylon:
        pylons = tuple(
            _pylon_task(mission, model, whole, i, t) for i, t in enumerate(mission.pylon.targets)
        )
    scans: tuple[BladeScanTask, ...] = ()
    if mission.blades:
        scans = tuple(
            _scan_task(mission, model, whole, i, s) for i, s in enumerate(mission.blades.scans)
        )
    obstacles = _fit_obstacles(mission, model, pylons, scans, budget)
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


def _box_text(lo: tuple[float, ...], hi: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{a:.4g}..{b:.4g}" for a, b in zip(lo, hi)) + "]"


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
    mission: Mission,
    model: StructureModel,
    whole: trimesh.proximity.ProximityQuery,
    index: int,
    target: PylonTarget,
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
        distance = float(query.on_surface(centre[None, :])[1][0])
        error = wanted - distance
        if abs(error) <= 1e-6 * max(1.0, wanted):
            break
        rho += error
    else:
        raise GeometryError(
            f"{where}: could not place the target at {wanted:g} m from the tower surface"
        )
    measured = float(whole.on_surface(centre[None, :])[1][0])
    half = tasks.half_size_m
    part, distance, inside = nearest_part(model, centre, exclude="tower")
    if inside:
        raise InfeasibleError(
            f"{where} ({target.name}): the target centre is inside the {part}; move the target"
        )
    if distance < wanted * (1 - 1e-6):
        raise InfeasibleError(
            f"{where} ({target.name}): the target is {distance:.3g} m from the {part}, closer "
            f"than tasks.pylon.standoff_m = {wanted:g} m (the standoff is to the nearest "
            "surface); move the target"
        )
    return PylonTask(
        name=target.name,
        centre_m=_vec(centre),
        lo=_vec(centre - half),
        hi=_vec(centre + half),
        dwell_s=tasks.dwell_s,
        standoff_m=tasks.standoff_m,
        measured_standoff_m=measured,
    )


def nearest_part(
    model: StructureModel, point: np.ndarray, exclude: str | None = None
) -> tuple[str, float, bool]:
    """The part nearest to ``point`` (other than ``exclude``), the distance to its surface
    and whether the point is inside it (a closed part's signed distance is > 0 inside)."""
    best = ("", math.inf, False)
    for name, mesh in model.parts.items():
        if name == exclude:
            continue
        query = trimesh.proximity.ProximityQuery(mesh)
        signed = float(query.signed_distance(point[None, :])[0])
        inside = signed > 0 and mesh.is_watertight
        if inside:
            return name, abs(signed), True
        if abs(signed) < best[1]:
            best = (name, abs(signed), False)
    return best


# --------------------------------------------------------------------------- blade scans


def half_extent(blade: BladeGeometry, span_m: float, normal: np.ndarray) -> float:
    """Largest ``(x − A(s))·normal`` over the blade's section at span ``s``."""
    from trimesh.intersections import mesh_plane

    eps = 1e-6 * blade.length
    span = min(max(span_m, eps), blade.length - eps)
    origin = blade.root + span * blade.direction
    segments = mesh_plane(blade.mesh, blade.direction, origin)
    if len(segments) == 0:
        raise GeometryError(
            f"blade {blade.number}: no section of the mesh at span {span_m:g} m "
            "(the blade is not a closed surface there)"
        )
    return float(((segments.reshape(-1, 3) - origin) @ normal).max())


def _scan_task(
    mission: Mission,
    model: StructureModel,
    whole: trimesh.proximity.ProximityQuery,
    index: int,
    scan: BladeScan,
) -> BladeScanTask:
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
    if speed > tasks.max_scan_speed_mps:
        raise MissionError(
            f"tasks.blades.dwell_s: scan {scan.name} is {length:.4g} m long; sweeping it in "
            f"dwell_s = {tasks.dwell_s:g} s needs {speed:.3g} m/s > max_scan_speed_mps = "
            f"{tasks.max_scan_speed_mps:g} (expected dwell_s >= "
            f"{length / tasks.max_scan_speed_mps:.4g})"
        )
    tol = tasks.tolerance_m
    inside = [p for s, p in zip(path.spans, path.points) if s0 <= s <= s1]
    mid = path.at(0.5 * (s0 + s1))
    checked = np.array([p0, mid, p1, *inside, *path.midpoints()])
    distances = whole.on_surface(checked)[1]
    measured = float(distances[1])
    if float(distances.min()) < tasks.standoff_m - tol:
        raise InfeasibleError(
            f"{where} ({scan.name}): the scan path comes {float(distances.min()):.3g} m from "
            f"the structure, closer than tasks.blades.standoff_m − tolerance_m = "
            f"{tasks.standoff_m - tol:g} m (another part is in the way)"
        )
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
        max_scan_speed_mps=tasks.max_scan_speed_mps,
        measured_standoff_m=measured,
        path_spans_m=tuple(float(s) for s in path.spans),
        path_m=tuple(_vec(p) for p in path.points),
        span_origin_m=_vec(blade.root),
        span_direction=_vec(blade.direction),
        span_start_m=float(s0),
        span_end_m=float(s1),
        tube_radius_m=float(tol - path.deviation_m),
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
    query = trimesh.proximity.ProximityQuery(blade.mesh)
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
    for _ in range(20):
        distance = query.on_surface(points)[1]
        error = standoff - distance
        if np.abs(error).max() <= 1e-6 * standoff:
            break
        points = points + error[:, None] * normal
    # Between stations, at the quarter points of every piece.
    w = np.array([0.25, 0.5, 0.75])[None, :, None]
    inner = (points[:-1, None] * (1 - w) + points[1:, None] * w).reshape(-1, 3)
    between = query.on_surface(inner)[1]
    final = query.on_surface(points)[1]
    deviation = float(max(np.abs(between - standoff).max(), np.abs(final - standoff).max()))
    return ScanPath(spans, points, deviation)


# --------------------------------------------------------------------------- obstacles


@dataclass(frozen=True, eq=False)
class _Slicing:
    part: str
    mesh: trimesh.Trimesh
    direction: np.ndarray | None


def protrusion_factor(direction: np.ndarray) -> float:
    """f(d): how far, per unit slab length, a slab's box sticks out from the axis line."""
    d2 = np.asarray(direction, float) ** 2 / float(np.dot(direction, direction))
    m = min(1.0, *(abs(1 - 2 * float(x)) for x in d2))
    return 0.5 * math.sqrt(max(0.0, 1 - m * m))


def slab_boxes(
    mesh: trimesh.Trimesh, direction: np.ndarray | None, count: int
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Exact bounding boxes of the surface of ``mesh`` in ``count`` equal slabs along
    ``direction`` (one box of the whole mesh when ``direction`` is None)."""
    verts = mesh.vertices
    if direction is None or count <= 1:
        return [(verts.min(axis=0), verts.max(axis=0))]
    t = verts @ direction
    t0, t1 = float(t.min()), float(t.max())
    planes = np.linspace(t0, t1, count + 1)
    lo = np.full((count, 3), np.inf)
    hi = np.full((count, 3), -np.inf)
    slab = np.clip(((t - t0) / (t1 - t0) * count).astype(int), 0, count - 1)
    np.minimum.at(lo, slab, verts)
    np.maximum.at(hi, slab, verts)
    edges = mesh.edges_unique
    ta, tb = t[edges[:, 0]], t[edges[:, 1]]
    va, vb = verts[edges[:, 0]], verts[edges[:, 1]]
    for j in range(1, count):
        tj = planes[j]
        mask = ((ta - tj) * (tb - tj) <= 0) & (ta != tb)
        if not np.any(mask):
            continue
        w = (tj - ta[mask]) / (tb[mask] - ta[mask])
        pts = va[mask] + w[:, None] * (vb[mask] - va[mask])
        for k in (j - 1, j):
            lo[k] = np.minimum(lo[k], pts.min(axis=0))
            hi[k] = np.maximum(hi[k], pts.max(axis=0))
    return [(lo[k], hi[k]) for k in range(count) if np.all(lo[k] <= hi[k])]


def _initial_count(mesh: trimesh.Trimesh, direction: np.ndarray, budget: float) -> int:
    t = mesh.vertices @ direction
    length = float(t.max() - t.min())
    if length <= 0:
        return 1
    mean_radius = float(mesh.area) / (2 * math.pi * length)
    ell = min(length, 8 * mean_radius) if mean_radius > 0 else length
    f = protrusion_factor(direction)
    if f > 1e-9:
        ell = min(ell, budget / f)
    return int(min(INITIAL_MAX_SLABS, max(1, math.ceil(length / ell - 1e-9))))


def _segment_box_distance(
    p0: np.ndarray, p1: np.ndarray, lo: np.ndarray, hi: np.ndarray
) -> np.ndarray:
    """Distance from the segment p0–p1 to each box (rows of ``lo``/``hi``).

    The distance to a convex set along a segment is convex in the segment parameter, so
    a ternary search per box (vectorised) finds the minimum.
    """

    def dist(t: np.ndarray) -> np.ndarray:
        p = p0 + t[:, None] * (p1 - p0)
        gap = np.maximum(np.maximum(lo - p, p - hi), 0.0)
        return np.asarray(np.linalg.norm(gap, axis=1))

    a = np.zeros(len(lo))
    b = np.ones(len(lo))
    for _ in range(80):
        m1, m2 = a + (b - a) / 3, b - (b - a) / 3
        left = dist(m1) <= dist(m2)
        b = np.where(left, m2, b)
        a = np.where(left, a, m1)
    return np.minimum(dist(0.5 * (a + b)), np.minimum(dist(a * 0), dist(a * 0 + 1)))


def _fit_obstacles(
    mission: Mission,
    model: StructureModel,
    pylons: tuple[PylonTask, ...],
    scans: tuple[BladeScanTask, ...],
    budget: float,
) -> tuple[Obstacle, ...]:
    margin = mission.safety.obstacle_margin_m
    slicings: list[_Slicing] = []
    blade_dirs = {f"blade_{b.number}": b.direction for b in model.blades}
    for name, mesh in model.parts.items():
        direction = np.array([0.0, 0.0, 1.0]) if name == "tower" else blade_dirs.get(name)
        slicings.append(_Slicing(name, mesh, direction))
    counts = {
        s.part: 1 if s.direction is None else _initial_count(s.mesh, s.direction, budget)
        for s in slicings
    }
    while True:
        boxes: list[tuple[str, str, np.ndarray, np.ndarray]] = []
        for s in slicings:
            fitted = slab_boxes(s.mesh, s.direction, counts[s.part])
            _check_cover(s, fitted)
            for k, (lo, hi) in enumerate(fitted):
                boxes.append((f"{s.part}_{k + 1}", s.part, lo - margin, hi + margin))
        conflicts = _conflicts(mission, pylons, scans, boxes)
        refinable = {boxes[j][1] for _, j, _ in conflicts if counts[boxes[j][1]] < MAX_SLABS} & {
            s.part for s in slicings if s.direction is not None
        }
        if not conflicts:
            break
        if not refinable:
            raise InfeasibleError(conflicts[0][2])
        for part in refinable:
            counts[part] = min(MAX_SLABS, 2 * counts[part])
    return tuple(Obstacle(n, p, _vec(lo), _vec(hi)) for n, p, lo, hi in boxes)


def _check_cover(slicing: _Slicing, boxes: list[tuple[np.ndarray, np.ndarray]]) -> None:
    """Every vertex of the part must lie in one of its (un-inflated) boxes."""
    verts = slicing.mesh.vertices
    lo = np.array([b[0] for b in boxes])
    hi = np.array([b[1] for b in boxes])
    scale = 1e-9 * max(1.0, float(np.abs(verts).max()))
    inside = np.all(
        (verts[:, None, :] >= lo[None] - scale) & (verts[:, None, :] <= hi[None] + scale), axis=2
    )
    if not np.all(inside.any(axis=1)):
        raise RuntimeError(f"obstacle boxes of {slicing.part} do not cover its mesh")


def _conflicts(
    mission: Mission,
    pylons: tuple[PylonTask, ...],
    scans: tuple[BladeScanTask, ...],
    boxes: list[tuple[str, str, np.ndarray, np.ndarray]],
) -> list[tuple[str, int, str]]:
    """(task, box index, message) for each task region that meets an obstacle box."""
    if not boxes:
        return []
    lo = np.array([b[2] for b in boxes])
    hi = np.array([b[3] for b in boxes])
    margin = mission.safety.obstacle_margin_m
    found = []
    for i, t in enumerate(pylons):
        tlo, thi = np.array(t.lo), np.array(t.hi)
        hit = np.all((tlo < hi) & (lo < thi), axis=1)
        for j in np.flatnonzero(hit):
            found.append(
                (
                    t.name,
                    int(j),
                    f"tasks.pylon.targets[{i}] ({t.name}): the target box "
                    f"{_box_text(t.lo, t.hi)} meets obstacle {boxes[j][0]} (the {boxes[j][1]} "
                    f"inflated by safety.obstacle_margin_m = {margin:g} m); increase "
                    "tasks.pylon.standoff_m or move the target",
                )
            )
    for i, s in enumerate(scans):
        points = np.array(s.path_m) if s.path_m else np.array([s.start_m, s.end_m])
        d = np.min(
            [_segment_box_distance(a, b, lo, hi) for a, b in itertools.pairwise(points)], axis=0
        )
        for j in np.flatnonzero(d < s.tube_radius()):
            found.append(
                (
                    s.name,
                    int(j),
                    f"tasks.blades.scans[{i}] ({s.name}): the scan path passes {d[j]:.3g} m from "
                    f"obstacle {boxes[j][0]} (the {boxes[j][1]} inflated by "
                    f"safety.obstacle_margin_m = {margin:g} m), closer than its tube radius "
                    f"{s.tube_radius():.3g} m (tasks.blades.tolerance_m = {s.tolerance_m:g} "
                    "less the path's deviation)",
                )
            )
    return found
