"""The geometric inspection problem shared by every stage after ``targets``.

A :class:`Scene` is what ``stlmission targets`` extracts from the mission and the
structure mesh: inflated obstacle boxes, pylon target boxes and blade scan tasks, next
to the normalised mission. It is the body of ``targets.json`` and is embedded in every
later artefact, so each stage reads only its predecessor's output.

All coordinates are metres in the mission's world frame (z up).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stlmission.kernel._types import Vec3
from stlmission.kernel.artefacts.codec import JsonCodec, meta, omit_none
from stlmission.maths.stl import Path
from stlmission.model.mission import Mission
from stlmission.model.mission_parsing import mission_from_dict


def _vec(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class Obstacle(JsonCodec):
    """An axis-aligned box that over-approximates part of the structure, already
    inflated by the mission's obstacle margin."""

    name: str
    part: str
    lo: Vec3 = field(metadata=meta(key="min_m"))
    hi: Vec3 = field(metadata=meta(key="max_m"))


@dataclass(frozen=True)
class PylonTask(JsonCodec):
    """Stay ``dwell_s`` inside the cube ``[lo, hi]`` centred ``standoff_m`` from the tower.

    ``measured_standoff_m`` is the distance from ``centre_m`` to the structure mesh, as
    measured by a proximity query when the task was extracted; ``surface_m`` is the
    tower's surface point nearest to the centre (what the camera inspects; targets files
    before 1.3 have none).
    """

    name: str
    centre_m: Vec3
    lo: Vec3 = field(metadata=meta(key="min_m"))
    hi: Vec3 = field(metadata=meta(key="max_m"))
    dwell_s: float
    standoff_m: float
    measured_standoff_m: float
    surface_m: Vec3 | None = field(default=None, metadata=meta(omit_if=omit_none))


def _without_path(value: Any, scan: BladeScanTask) -> bool:
    return not scan.path_m


_PATH_FIELD = meta(omit_if=_without_path)


@dataclass(frozen=True)
class BladeScanTask(JsonCodec):
    """Sweep one side of one blade along the scan line ``start_m`` → ``end_m`` (either
    direction) within ``dwell_s``, at ``standoff_m ± tolerance_m`` from the surface, no
    faster than ``max_scan_speed_mps``.

    The distance to the blade surface used in the specification is the distance to a
    tapered segment (a cone frustum) along the blade axis from ``axis_start_m``
    (radius ``radius_start_m``) to ``axis_end_m`` (radius ``radius_end_m``), the radii
    being the blade's half-extent on the scanned side. It is smooth and cheap inside the
    optimiser, and on the scan line it equals the standoff. ``side_normal`` is the unit
    vector from the axis towards the scanned side; ``[lo, hi]`` is a box around the scan
    line, inflated by the tolerance. ``measured_standoff_m`` is the mesh distance of the
    scan line's midpoint, measured when the task was extracted.

    The scan *path* is what the specification uses: ``path_m`` are points at the standoff
    from the scanned side at span coordinates ``path_spans_m`` along the blade axis
    (origin ``span_origin_m``, unit ``span_direction``), a polyline that follows the
    blade's taper, twist and pre-bend (:class:`~stlmission.maths.stl.environment.Path`). The
    drone must stay within ``tube_radius_m`` of it at its own span station and sweep the
    span coordinate from ``span_start_m`` to ``span_end_m`` (either way). Tasks written
    without a path (older files) get the straight scan line as their path, with the
    tolerance as tube radius.
    """

    name: str
    blade: int
    side: str
    start_m: Vec3
    end_m: Vec3
    axis_start_m: Vec3
    axis_end_m: Vec3
    radius_start_m: float
    radius_end_m: float
    side_normal: Vec3
    lo: Vec3 = field(metadata=meta(key="min_m"))
    hi: Vec3 = field(metadata=meta(key="max_m"))
    dwell_s: float
    standoff_m: float
    tolerance_m: float
    max_scan_speed_mps: float
    measured_standoff_m: float
    # The path fields are written together, only for a task that has a path (1.2).
    path_spans_m: tuple[float, ...] = field(default=(), metadata=_PATH_FIELD)
    path_m: tuple[Vec3, ...] = field(default=(), metadata=_PATH_FIELD)
    span_origin_m: Vec3 | None = field(default=None, metadata=_PATH_FIELD)
    span_direction: Vec3 | None = field(default=None, metadata=_PATH_FIELD)
    span_start_m: float | None = field(default=None, metadata=_PATH_FIELD)
    span_end_m: float | None = field(default=None, metadata=_PATH_FIELD)
    tube_radius_m: float | None = field(default=None, metadata=_PATH_FIELD)

    def _axis_frame(self) -> tuple[Vec3, Vec3, float, float]:
        """(origin, unit direction, span start, span end) of the span coordinate."""
        if (
            self.span_origin_m is not None
            and self.span_direction is not None
            and self.span_start_m is not None
            and self.span_end_m is not None
        ):
            return self.span_origin_m, self.span_direction, self.span_start_m, self.span_end_m
        a = [float(c) for c in self.axis_start_m]
        d = [float(b - c) for b, c in zip(self.axis_end_m, a)]
        length = sum(c * c for c in d) ** 0.5
        return _vec(a), _vec([c / length for c in d]), 0.0, length

    def span_window(self) -> tuple[float, float]:
        """The span coordinates the sweep must cover, from start to end."""
        _, _, s0, s1 = self._axis_frame()
        return s0, s1

    def tube_radius(self) -> float:
        """The radius of the tube around the path (the tolerance for an old task)."""
        return self.tolerance_m if self.tube_radius_m is None else self.tube_radius_m

    def path(self) -> Any:
        """The scan path as a :class:`~stlmission.maths.stl.environment.Path`.

        Built (and checked) once per task: the spec asks for it hundreds of times. The
        Path is immutable, so the one instance is shared.
        """
        cached = self.__dict__.get("_path")
        if cached is not None:
            return cached

        origin, direction, s0, s1 = self._axis_frame()
        if self.path_m:
            path = Path(origin, direction, self.path_spans_m, self.path_m)
        else:
            path = Path(origin, direction, (s0, s1), (self.start_m, self.end_m))
        object.__setattr__(self, "_path", path)  # frozen: not a field, so eq/repr ignore it
        return path


def _without_file(value: Any, source: StructureSource) -> bool:
    return source.path is None


@dataclass(frozen=True)
class StructureSource(JsonCodec):
    """Where the structure came from: ``"parametric"`` (rebuilt from the mission's
    turbine section) or ``"mesh"`` (the file as written in the mission, with its sha256,
    so a later stage can reload it and check it is the same file)."""

    kind: str
    path: str | None = field(default=None, metadata=meta(omit_if=omit_none))
    sha256: str | None = field(default=None, metadata=meta(omit_if=_without_file))


def _encode_mission(mission: Mission, scene: Scene) -> dict[str, Any]:
    return mission.to_dict()


def _decode_mission(data: Any, path: str, source: str) -> Mission:
    # The mission loader validates the embedded mission in full, naming the path.
    return mission_from_dict(data, f"{source} {path}")


def _no_warnings(value: tuple[str, ...], scene: Scene) -> bool:
    return not value


@dataclass(frozen=True)
class Scene(JsonCodec):
    """The mission with everything geometry extracted from it."""

    mission: Mission = field(metadata=meta(encode=_encode_mission, decode=_decode_mission))
    structure: StructureSource
    obstacles: tuple[Obstacle, ...]
    pylons: tuple[PylonTask, ...] = field(metadata=meta(key="pylon_targets"))
    scans: tuple[BladeScanTask, ...] = field(metadata=meta(key="blade_scans"))
    #: Volume of the obstacle boxes over the volume of the (un-inflated) structure mesh.
    obstacle_volume_ratio: float
    #: Parts nearer a task than its standoff that keep the margin and the view
    #: (:mod:`stlmission.geometry.views`), one sentence each.
    warnings: tuple[str, ...] = field(default=(), metadata=meta(omit_if=_no_warnings))

    @property
    def task_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.pylons) + tuple(s.name for s in self.scans)

    def summary(self) -> str:
        return (
            f"{len(self.pylons)} pylon targets, {len(self.scans)} blade scans, "
            f"{len(self.obstacles)} obstacle boxes ({self.obstacle_volume_ratio:.3g} times "
            f"the structure's volume), {len(self.mission.fleet)} drones"
        )
