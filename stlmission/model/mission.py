"""The mission file: a YAML description of the whole planning problem.

Units are in the field names: ``_m`` metres, ``_s`` seconds, ``_mps`` m/s, ``_mps2``
m/s², ``_deg`` degrees. The file is read with ``yaml.safe_load`` into frozen dataclasses;
unknown keys, wrong types, NaN/inf and out-of-range values are errors that name the file
and the field path. The same dataclasses validate themselves when built from Python
(``__post_init__`` raises :class:`FieldError`, a ``ValueError`` naming the field).

The normalised mission (:meth:`Mission.to_dict`) is embedded in every artefact so each
stage reads only its predecessor's output.

This module holds the validated dataclasses and the entry points :func:`load_mission`
and :func:`mission_from_dict`; reading the YAML layout field by field, and the checks
that involve several sections, are in :mod:`stlmission.model.mission_parsing`.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field, fields
from typing import Any, Literal

from stlmission.kernel._types import Vec3
from stlmission.maths.dynamics import Grid, Limits
from stlmission.model._checks import FieldError, _finite, _positive
from stlmission.model.camera import Camera, Imaging

MISSION_FORMAT_VERSION = "1.0"
BladeSide = Literal["leading", "trailing", "pressure", "suction"]
BLADE_SIDES: tuple[BladeSide, ...] = ("leading", "trailing", "pressure", "suction")
#: Rotor rotation sense, as seen by an observer upwind of the rotor looking at it.
RotationSense = Literal["clockwise", "counterclockwise"]
ROTATION_SENSES: tuple[RotationSense, ...] = ("clockwise", "counterclockwise")
_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def _rotation(value: str) -> None:
    if value not in ROTATION_SENSES:
        raise FieldError("rotation", f"Expected rotation in {ROTATION_SENSES}.")


def _identifier(name: str, what: str) -> None:
    if not _NAME.match(name):
        raise FieldError(
            "name", f"Expected {what} to be an identifier (letters, digits, _), got {name!r}."
        )


@dataclass(frozen=True)
class Box:
    """An axis-aligned box ``[lo, hi]`` in metres."""

    lo: Vec3
    hi: Vec3

    def __post_init__(self) -> None:
        _finite(self, "lo", "hi")
        if any(a >= b for a, b in zip(self.lo, self.hi)):
            raise FieldError("max_m", "Expected max_m > min_m on every axis.")

    def contains(self, point: tuple[float, ...], margin: float = 0.0) -> bool:
        """Whether ``point`` lies inside the box shrunk by ``margin``."""
        return all(a + margin <= p <= b - margin for a, p, b in zip(self.lo, point, self.hi))

    def to_dict(self) -> dict[str, Any]:
        return {"min_m": list(self.lo), "max_m": list(self.hi)}


@dataclass(frozen=True)
class Drone:
    """One multirotor: its name, home (depot) and per-axis symmetric limits."""

    name: str
    home_m: Vec3
    max_velocity_mps: Vec3
    max_acceleration_mps2: Vec3
    endurance_s: float | None = None
    #: The drone's own camera; ``None``: the fleet's (:attr:`Mission.camera`), if any.
    camera: Camera | None = None

    def __post_init__(self) -> None:
        _identifier(self.name, "a drone name")
        _finite(self, "home_m")
        _positive(self, "max_velocity_mps", "max_acceleration_mps2")
        if self.endurance_s is not None:
            _positive(self, "endurance_s")

    @property
    def limits(self) -> Limits:
        """The drone's limits as the primitive's type: the one conversion, so that
        allocation, refine and the certificate share it."""
        return Limits(self.max_velocity_mps, self.max_acceleration_mps2)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "name": self.name,
            "home_m": list(self.home_m),
            "max_velocity_mps": list(self.max_velocity_mps),
            "max_acceleration_mps2": list(self.max_acceleration_mps2),
        }
        if self.endurance_s is not None:
            out["endurance_s"] = self.endurance_s
        if self.camera is not None:
            out["camera"] = self.camera.to_dict()
        return out


@dataclass(frozen=True)
class Turbine:
    """A parametric horizontal-axis wind turbine (defaults: NREL 5-MW reference).

    The tower stands at ``position_m`` (base centre). The rotor axis is horizontal,
    pointing from the tower towards the hub along heading ``yaw_deg`` (0 = +x, 90 = +y);
    the hub centre is ``overhang_m`` ahead of the tower axis at ``hub_height_m``.
    ``rotor_azimuth_deg`` is the angle of blade 1 in the rotor plane, measured from
    straight down (0 = blade 1 points down along the tower: the usual parked "Y").
    ``rotation`` is the sense the rotor turns in, seen from upwind; utility turbines
    (NREL 5-MW, IEA 15-MW) turn clockwise. It decides which edge of a blade leads (see
    :func:`stlmission.geometry.turbine.side_normal`).
    The nacelle size is not in the NREL definition; the default box is our choice.
    """

    position_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    hub_height_m: float = 90.0
    tower_base_radius_m: float = 3.0
    tower_top_radius_m: float = 1.935
    nacelle_size_m: Vec3 = (14.0, 4.0, 4.0)
    overhang_m: float = 5.0
    hub_radius_m: float = 1.5
    blade_count: int = 3
    blade_length_m: float = 61.5
    blade_root_chord_m: float = 3.54
    blade_max_chord_m: float = 4.65
    blade_max_chord_span_m: float = 12.5
    blade_tip_chord_m: float = 1.42
    blade_thickness_ratio: float = 0.3
    rotor_azimuth_deg: float = 0.0
    rotation: RotationSense = "clockwise"

    def __post_init__(self) -> None:
        _rotation(self.rotation)
        _finite(self, "position_m", "yaw_deg", "rotor_azimuth_deg")
        _positive(
            self,
            "hub_height_m",
            "tower_base_radius_m",
            "tower_top_radius_m",
            "nacelle_size_m",
            "overhang_m",
            "hub_radius_m",
            "blade_length_m",
            "blade_root_chord_m",
            "blade_max_chord_m",
            "blade_max_chord_span_m",
            "blade_tip_chord_m",
            "blade_thickness_ratio",
        )
        if self.blade_count < 1:
            raise FieldError("blade_count", "Expected blade_count >= 1.")
        if self.blade_max_chord_span_m >= self.blade_length_m:
            raise FieldError(
                "blade_max_chord_span_m", "Expected blade_max_chord_span_m < blade_length_m."
            )
        if self.blade_thickness_ratio > 1:
            raise FieldError("blade_thickness_ratio", "Expected blade_thickness_ratio <= 1.")
        if self.blade_length_m + self.hub_radius_m >= self.hub_height_m:
            raise FieldError(
                "blade_length_m",
                "Expected the blade tip to clear the ground "
                "(hub_radius_m + blade_length_m < hub_height_m).",
            )

    def to_dict(self) -> dict[str, Any]:
        return {"turbine": {f.name: _plain(getattr(self, f.name)) for f in fields(self)}}


@dataclass(frozen=True)
class MeshStructure:
    """A structure given as a mesh file (STL, OBJ, PLY, GLB).

    ``path`` is resolved against the mission file's folder. Vertices are multiplied by
    ``scale_m_per_unit``, rotated by ``yaw_deg`` about +z, then moved by ``position_m``.
    ``rotation`` is the rotor's sense of rotation seen from upwind; the blunt (leading)
    edge of every blade found in the mesh must face that way (checked when loading).

    ``rotor_azimuth_deg`` parks the rotor: the blade and hub parts are turned rigidly
    about the rotor axis (through the hub centre, both as segmentation finds them) so
    that blade 1 lies at this azimuth, with the meaning of
    :attr:`Turbine.rotor_azimuth_deg` (from straight down, growing counter-clockwise seen
    from upwind; 0 = blade 1 down along the tower). Blade 1's azimuth in the file is that
    of its axis as segmentation finds it. ``None`` (the default) keeps the rotor as the
    file has it. See :func:`stlmission.geometry.segmentation.park_rotor`.
    """

    path: str
    scale_m_per_unit: float = 1.0
    position_m: Vec3 = (0.0, 0.0, 0.0)
    yaw_deg: float = 0.0
    rotation: RotationSense = "clockwise"
    rotor_azimuth_deg: float | None = None

    def __post_init__(self) -> None:
        _rotation(self.rotation)
        _positive(self, "scale_m_per_unit")
        _finite(self, "position_m", "yaw_deg")
        if self.rotor_azimuth_deg is not None:
            _finite(self, "rotor_azimuth_deg")

    def to_dict(self) -> dict[str, Any]:
        # An unset rotor_azimuth_deg is left out: missions without it keep their bytes.
        return {
            "mesh": {
                f.name: _plain(getattr(self, f.name))
                for f in fields(self)
                if getattr(self, f.name) is not None
            }
        }


Structure = Turbine | MeshStructure


@dataclass(frozen=True)
class PylonTarget:
    """A point of the tower to inspect: height above the tower base and azimuth.

    The azimuth is measured about +z from the rotor's heading (0 = the rotor side).
    """

    name: str
    height_m: float
    azimuth_deg: float

    def __post_init__(self) -> None:
        _identifier(self.name, "a target name")
        _positive(self, "height_m")
        _finite(self, "azimuth_deg")


@dataclass(frozen=True)
class PylonTasks:
    """Tower inspection: stay ``dwell_s`` in a cube of half-size ``half_size_m`` whose
    centre is ``standoff_m`` from the tower surface."""

    standoff_m: float
    dwell_s: float
    half_size_m: float
    targets: tuple[PylonTarget, ...]
    imaging: Imaging | None = None

    def __post_init__(self) -> None:
        _positive(self, "standoff_m", "dwell_s", "half_size_m")


@dataclass(frozen=True)
class BladeScan:
    """One side of one blade to scan (blades are numbered from 1)."""

    name: str
    blade: int
    side: BladeSide

    def __post_init__(self) -> None:
        _identifier(self.name, "a scan name")
        if self.blade < 1:
            raise FieldError("blade", "Expected blade >= 1.")
        if self.side not in BLADE_SIDES:
            raise FieldError("side", f"Expected side in {BLADE_SIDES}.")


@dataclass(frozen=True)
class BladeTasks:
    """Blade inspection: sweep a side, at ``standoff_m`` ± ``tolerance_m`` from the surface,
    for ``dwell_s``, no faster than ``max_scan_speed_mps``, over the span between
    ``span_start_m`` and ``span_end_m`` (distances from the blade root)."""

    standoff_m: float
    tolerance_m: float
    dwell_s: float
    max_scan_speed_mps: float
    span_start_m: float
    span_end_m: float
    scans: tuple[BladeScan, ...]
    imaging: Imaging | None = None

    def __post_init__(self) -> None:
        _positive(self, "standoff_m", "tolerance_m", "dwell_s", "max_scan_speed_mps")
        if self.tolerance_m >= self.standoff_m:
            raise FieldError("tolerance_m", "Expected tolerance_m < standoff_m.")
        if not 0 <= self.span_start_m < self.span_end_m:
            raise FieldError("span_end_m", "Expected 0 <= span_start_m < span_end_m.")


@dataclass(frozen=True)
class Safety:
    """Γ_dis (``separation_m``) between drones; obstacle inflation ``obstacle_margin_m``."""

    separation_m: float
    obstacle_margin_m: float

    def __post_init__(self) -> None:
        _positive(self, "separation_m", "obstacle_margin_m")


AllocationObjective = Literal["makespan", "total"]


@dataclass(frozen=True)
class SolverSettings:
    """Numerical settings of allocation and refinement."""

    segment_time_s: float = 1.0
    sample_period_s: float = 0.5
    smoothing: float = 10.0
    max_iterations: int = 500
    allocation_objective: AllocationObjective = "makespan"
    allocation_time_limit_s: float = 30.0
    seed: int = 0

    def __post_init__(self) -> None:
        _positive(self, "segment_time_s", "sample_period_s", "smoothing")
        _positive(self, "allocation_time_limit_s")
        if self.max_iterations < 1:
            raise FieldError("max_iterations", "Expected max_iterations >= 1.")
        ratio = self.segment_time_s / self.sample_period_s
        if abs(ratio - round(ratio)) > 1e-9:
            raise FieldError(
                "sample_period_s", "Expected segment_time_s to be a multiple of sample_period_s."
            )
        if self.allocation_objective not in ("makespan", "total"):
            raise FieldError("allocation_objective", "Expected makespan or total.")

    @property
    def samples_per_segment(self) -> int:
        return round(self.segment_time_s / self.sample_period_s)

    @property
    def grid(self) -> Grid:
        """The plans' sample grid: ``samples_per_segment`` samples per segment of
        ``segment_time_s`` (built once by the caller and passed down as an argument)."""
        return Grid(self.segment_time_s, self.samples_per_segment)


#: The built-in vehicle sets of ``stlmission fly`` (:mod:`stlmission.fly.vehicle`).
FLIGHT_VEHICLES = ("crazyflie", "hummingbird", "inspection")
#: The flight controllers (:mod:`stlmission.fly.control`): ``dob`` and rotorpy's ``se3``.
FLIGHT_CONTROLLERS = ("dob", "se3")


@dataclass(frozen=True)
class FlightSettings:
    """The mission's ``flight`` section: what ``run`` flies each plan on and how often.

    Flight *i* has gust seed *i* and the mean wind ``wind_mean_mps`` blowing towards
    ``wind_headings_deg[i mod H]`` with Dryden gusts of σ ``wind_gust_mps``
    (:mod:`stlmission.fly.margin`); ``max_rounds`` bounds the plan → fly → tighten loop
    (the first plan included). ``vehicle`` is a name of :data:`FLIGHT_VEHICLES` or a
    parameter YAML file, relative to the mission file.
    """

    vehicle: str
    controller: str = "dob"
    wind_mean_mps: float = 0.0
    wind_gust_mps: float = 0.0
    wind_headings_deg: tuple[float, ...] = (0.0,)
    flights: int = 59
    confidence: float = 0.95
    max_rounds: int = 3
    rate_hz: float = 100.0

    def __post_init__(self) -> None:
        if self.vehicle not in FLIGHT_VEHICLES and not self.vehicle.lower().endswith(
            (".yaml", ".yml")
        ):
            raise FieldError(
                "vehicle",
                f"Expected one of {', '.join(FLIGHT_VEHICLES)} or a parameter .yaml file.",
            )
        if self.controller not in FLIGHT_CONTROLLERS:
            raise FieldError("controller", f"Expected one of {', '.join(FLIGHT_CONTROLLERS)}.")
        for name in ("wind_mean_mps", "wind_gust_mps"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value >= 0):
                raise FieldError(name, f"Expected {name} >= 0.")
        if not self.wind_headings_deg:
            raise FieldError("wind_headings_deg", "Expected at least one heading.")
        _finite(self, "wind_headings_deg")
        if self.flights < 1:
            raise FieldError("flights", "Expected flights >= 1.")
        if not 0.0 < self.confidence < 1.0:
            raise FieldError("confidence", "Expected 0 < confidence < 1.")
        if self.max_rounds < 1:
            raise FieldError("max_rounds", "Expected max_rounds >= 1.")
        _positive(self, "rate_hz")

    def to_dict(self) -> dict[str, Any]:
        """The section in the YAML layout."""
        return {
            "vehicle": self.vehicle,
            "controller": self.controller,
            "wind": {
                "mean_mps": self.wind_mean_mps,
                "gust_mps": self.wind_gust_mps,
                "headings_deg": list(self.wind_headings_deg),
            },
            "flights": self.flights,
            "confidence": self.confidence,
            "max_rounds": self.max_rounds,
            "rate_hz": self.rate_hz,
        }


@dataclass(frozen=True)
class Mission:
    """The whole planning problem."""

    name: str
    horizon_s: float
    robustness_threshold: float
    workspace: Box
    fleet: tuple[Drone, ...]
    structure: Structure
    home_half_size_m: float
    home_hold_s: float
    pylon: PylonTasks | None
    blades: BladeTasks | None
    safety: Safety
    solver: SolverSettings = field(default_factory=SolverSettings)
    weights: dict[str, float] = field(default_factory=dict)
    extra_clauses: tuple[str, ...] = ()
    flight: FlightSettings | None = None
    #: The fleet's default camera (each drone may have its own instead).
    camera: Camera | None = None
    #: Folder against which a relative mesh path is resolved; not part of the artefacts,
    #: so that the same mission gives the same bytes wherever it lies.
    base_dir: str = field(default=".", compare=False)
    #: The file the mission was read from ("" when built in code or read from an
    #: artefact), named by errors found later in its geometry; not part of the artefacts.
    source: str = field(default="", compare=False)

    def __post_init__(self) -> None:
        _positive(self, "horizon_s", "home_half_size_m", "home_hold_s")
        if not (math.isfinite(self.robustness_threshold) and self.robustness_threshold >= 0):
            raise FieldError("robustness_threshold", "Expected robustness_threshold >= 0.")
        if not self.fleet:
            raise FieldError("fleet", "Expected at least one drone.")

    @property
    def task_names(self) -> tuple[str, ...]:
        pylons = tuple(t.name for t in self.pylon.targets) if self.pylon else ()
        scans = tuple(s.name for s in self.blades.scans) if self.blades else ()
        return pylons + scans

    @property
    def has_camera(self) -> bool:
        """Whether the mission plans the camera (every drone has one, every task its
        imaging requirement: checked when the mission is read)."""
        return any(self.camera_of(d.name) is not None for d in self.fleet)

    def camera_of(self, drone: str) -> Camera | None:
        """The camera of ``drone``: its own, else the fleet's."""
        own = self.drone(drone).camera
        return own if own is not None else self.camera

    def imaging_of(self, task: str) -> Imaging | None:
        """The imaging requirement of a task (by name)."""
        if self.pylon and any(t.name == task for t in self.pylon.targets):
            return self.pylon.imaging
        if self.blades and any(s.name == task for s in self.blades.scans):
            return self.blades.imaging
        raise KeyError(task)

    def drone(self, name: str) -> Drone:
        for drone in self.fleet:
            if drone.name == name:
                return drone
        raise KeyError(name)

    def to_dict(self) -> dict[str, Any]:
        """The normalised mission, in the same layout as the YAML file."""
        tasks: dict[str, Any] = {
            "home_half_size_m": self.home_half_size_m,
            "home_hold_s": self.home_hold_s,
        }
        if self.pylon:
            tasks["pylon"] = {
                "standoff_m": self.pylon.standoff_m,
                "dwell_s": self.pylon.dwell_s,
                "half_size_m": self.pylon.half_size_m,
                "targets": [
                    {"name": t.name, "height_m": t.height_m, "azimuth_deg": t.azimuth_deg}
                    for t in self.pylon.targets
                ],
            }
            if self.pylon.imaging is not None:
                tasks["pylon"]["imaging"] = self.pylon.imaging.to_dict()
        if self.blades:
            b = self.blades
            tasks["blades"] = {
                "standoff_m": b.standoff_m,
                "tolerance_m": b.tolerance_m,
                "dwell_s": b.dwell_s,
                "max_scan_speed_mps": b.max_scan_speed_mps,
                "span_start_m": b.span_start_m,
                "span_end_m": b.span_end_m,
                "scans": [{"name": s.name, "blade": s.blade, "side": s.side} for s in b.scans],
            }
            if b.imaging is not None:
                tasks["blades"]["imaging"] = b.imaging.to_dict()
        out: dict[str, Any] = {
            "format_version": MISSION_FORMAT_VERSION,
            "name": self.name,
            "horizon_s": self.horizon_s,
            "robustness_threshold": self.robustness_threshold,
            "workspace": self.workspace.to_dict(),
            "fleet": [d.to_dict() for d in self.fleet],
            "structure": self.structure.to_dict(),
            "tasks": tasks,
            "safety": {
                "separation_m": self.safety.separation_m,
                "obstacle_margin_m": self.safety.obstacle_margin_m,
            },
            "solver": {f.name: getattr(self.solver, f.name) for f in fields(self.solver)},
            "weights": dict(sorted(self.weights.items())),
            "extra_clauses": list(self.extra_clauses),
        }
        if self.camera is not None:  # missions without a camera keep their bytes
            out["camera"] = self.camera.to_dict()
        if self.flight is not None:  # likewise without a flight section
            out["flight"] = self.flight.to_dict()
        return out


def _plain(value: Any) -> Any:
    return list(value) if isinstance(value, tuple) else value


#: Most drone-samples (``(horizon_s / sample_period_s + 1) × drones``) a mission may
#: ask the trajectory optimiser for; the largest shipped mission needs 2,166.
MAX_DRONE_SAMPLES = 100_000
#: Rough memory of the optimisation problem per drone-sample (CasADi graph, IPOPT).
BYTES_PER_DRONE_SAMPLE = 20_000
#: Most operator clauses (each is added to the optimisation problem).
MAX_EXTRA_CLAUSES = 100


# --------------------------------------------------------------------------- loading
