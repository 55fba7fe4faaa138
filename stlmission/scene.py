"""The geometric inspection problem shared by every stage after ``targets``.

A :class:`Scene` is what ``stlmission targets`` extracts from the mission and the
structure mesh: inflated obstacle boxes, pylon target boxes and blade scan tasks, next
to the normalised mission. It is the body of ``targets.json`` and is embedded in every
later artefact, so each stage reads only its predecessor's output.

All coordinates are metres in the mission's world frame (z up).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from stlmission.mission import Mission, mission_from_dict

Vec3 = tuple[float, float, float]


def _vec(values: Any) -> Vec3:
    x, y, z = (float(v) for v in values)
    return (x, y, z)


@dataclass(frozen=True)
class Obstacle:
    """An axis-aligned box that over-approximates part of the structure, already
    inflated by the mission's obstacle margin."""

    name: str
    part: str
    lo: Vec3
    hi: Vec3

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "part": self.part,
            "min_m": list(self.lo),
            "max_m": list(self.hi),
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Obstacle:
        return cls(d["name"], d["part"], _vec(d["min_m"]), _vec(d["max_m"]))


@dataclass(frozen=True)
class PylonTask:
    """Stay ``dwell_s`` inside the cube ``[lo, hi]`` centred ``standoff_m`` from the tower.

    ``measured_standoff_m`` is the distance from ``centre_m`` to the structure mesh, as
    measured by a proximity query when the task was extracted.
    """

    name: str
    centre_m: Vec3
    lo: Vec3
    hi: Vec3
    dwell_s: float
    standoff_m: float
    measured_standoff_m: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "centre_m": list(self.centre_m),
            "min_m": list(self.lo),
            "max_m": list(self.hi),
            "dwell_s": self.dwell_s,
            "standoff_m": self.standoff_m,
            "measured_standoff_m": self.measured_standoff_m,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> PylonTask:
        return cls(
            d["name"],
            _vec(d["centre_m"]),
            _vec(d["min_m"]),
            _vec(d["max_m"]),
            d["dwell_s"],
            d["standoff_m"],
            d["measured_standoff_m"],
        )


@dataclass(frozen=True)
class BladeScanTask:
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
    blade's taper, twist and pre-bend (:class:`~stlmission.stl.environment.Path`). The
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
    lo: Vec3
    hi: Vec3
    dwell_s: float
    standoff_m: float
    tolerance_m: float
    max_scan_speed_mps: float
    measured_standoff_m: float
    path_spans_m: tuple[float, ...] = ()
    path_m: tuple[Vec3, ...] = ()
    span_origin_m: Vec3 | None = None
    span_direction: Vec3 | None = None
    span_start_m: float | None = None
    span_end_m: float | None = None
    tube_radius_m: float | None = None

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
        """The scan path as a :class:`~stlmission.stl.environment.Path`.

        Built (and checked) once per task: the spec asks for it hundreds of times. The
        Path is immutable, so the one instance is shared.
        """
        cached = self.__dict__.get("_path")
        if cached is not None:
            return cached
        from stlmission.stl import Path

        origin, direction, s0, s1 = self._axis_frame()
        if self.path_m:
            path = Path(origin, direction, self.path_spans_m, self.path_m)
        else:
            path = Path(origin, direction, (s0, s1), (self.start_m, self.end_m))
        object.__setattr__(self, "_path", path)  # frozen: not a field, so eq/repr ignore it
        return path

    def to_dict(self) -> dict[str, Any]:
        out = self._base_dict()
        if self.path_m:
            out.update(
                path_spans_m=list(self.path_spans_m),
                path_m=[list(p) for p in self.path_m],
                span_origin_m=list(self.span_origin_m or ()),
                span_direction=list(self.span_direction or ()),
                span_start_m=self.span_start_m,
                span_end_m=self.span_end_m,
                tube_radius_m=self.tube_radius_m,
            )
        return out

    def _base_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "blade": self.blade,
            "side": self.side,
            "start_m": list(self.start_m),
            "end_m": list(self.end_m),
            "axis_start_m": list(self.axis_start_m),
            "axis_end_m": list(self.axis_end_m),
            "radius_start_m": self.radius_start_m,
            "radius_end_m": self.radius_end_m,
            "side_normal": list(self.side_normal),
            "min_m": list(self.lo),
            "max_m": list(self.hi),
            "dwell_s": self.dwell_s,
            "standoff_m": self.standoff_m,
            "tolerance_m": self.tolerance_m,
            "max_scan_speed_mps": self.max_scan_speed_mps,
            "measured_standoff_m": self.measured_standoff_m,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> BladeScanTask:
        return cls(
            name=d["name"],
            blade=d["blade"],
            side=d["side"],
            start_m=_vec(d["start_m"]),
            end_m=_vec(d["end_m"]),
            axis_start_m=_vec(d["axis_start_m"]),
            axis_end_m=_vec(d["axis_end_m"]),
            radius_start_m=d["radius_start_m"],
            radius_end_m=d["radius_end_m"],
            side_normal=_vec(d["side_normal"]),
            lo=_vec(d["min_m"]),
            hi=_vec(d["max_m"]),
            dwell_s=d["dwell_s"],
            standoff_m=d["standoff_m"],
            tolerance_m=d["tolerance_m"],
            max_scan_speed_mps=d["max_scan_speed_mps"],
            measured_standoff_m=d["measured_standoff_m"],
            path_spans_m=tuple(float(s) for s in d.get("path_spans_m", ())),
            path_m=tuple(_vec(p) for p in d.get("path_m", ())),
            span_origin_m=_vec(d["span_origin_m"]) if "span_origin_m" in d else None,
            span_direction=_vec(d["span_direction"]) if "span_direction" in d else None,
            span_start_m=d.get("span_start_m"),
            span_end_m=d.get("span_end_m"),
            tube_radius_m=d.get("tube_radius_m"),
        )


@dataclass(frozen=True)
class StructureSource:
    """Where the structure came from: ``"parametric"`` (rebuilt from the mission's
    turbine section) or ``"mesh"`` (the file as written in the mission, with its sha256,
    so a later stage can reload it and check it is the same file)."""

    kind: str
    path: str | None = None
    sha256: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"kind": self.kind}
        if self.path is not None:
            out["path"] = self.path
            out["sha256"] = self.sha256
        return out

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> StructureSource:
        return cls(d["kind"], d.get("path"), d.get("sha256"))


@dataclass(frozen=True)
class Scene:
    """The mission with everything geometry extracted from it."""

    mission: Mission
    structure: StructureSource
    obstacles: tuple[Obstacle, ...]
    pylons: tuple[PylonTask, ...]
    scans: tuple[BladeScanTask, ...]
    #: Volume of the obstacle boxes over the volume of the (un-inflated) structure mesh.
    obstacle_volume_ratio: float

    @property
    def task_names(self) -> tuple[str, ...]:
        return tuple(t.name for t in self.pylons) + tuple(s.name for s in self.scans)

    def summary(self) -> str:
        return (
            f"{len(self.pylons)} pylon targets, {len(self.scans)} blade scans, "
            f"{len(self.obstacles)} obstacle boxes (volume ratio "
            f"{self.obstacle_volume_ratio:.2f}), {len(self.mission.fleet)} drones"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "mission": self.mission.to_dict(),
            "structure": self.structure.to_dict(),
            "obstacles": [o.to_dict() for o in self.obstacles],
            "pylon_targets": [t.to_dict() for t in self.pylons],
            "blade_scans": [s.to_dict() for s in self.scans],
            "obstacle_volume_ratio": self.obstacle_volume_ratio,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "<artefact>") -> Scene:
        return cls(
            mission=mission_from_dict(d["mission"], f"{source} $.mission"),
            structure=StructureSource.from_dict(d["structure"]),
            obstacles=tuple(Obstacle.from_dict(o) for o in d["obstacles"]),
            pylons=tuple(PylonTask.from_dict(t) for t in d["pylon_targets"]),
            scans=tuple(BladeScanTask.from_dict(s) for s in d["blade_scans"]),
            obstacle_volume_ratio=d["obstacle_volume_ratio"],
        )
