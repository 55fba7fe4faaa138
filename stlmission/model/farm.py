"""The farm mission: many turbines, ground stations, per-drone batteries, the day's window.

A farm file is a YAML mapping with ``turbines`` (each with its structure section, as in a
mission, and optionally its own ``tasks``), ``stations`` (launch, landing and
battery-swap points), a ``fleet`` whose drones belong to a station and carry a
``battery``, the shared ``tasks`` template, and the day's ``window``. The ``safety`` and
``solver`` sections are a mission's. Every field is checked as a mission's is: unknown
keys, wrong types and out-of-range values fail with ``file: field.path: what was
expected``.

Each turbine becomes a *site mission* (:meth:`FarmMission.site_mission`): an ordinary
:class:`~stlmission.model.mission.Mission` with that turbine as its structure, the farm's
workspace and the drones at their station pads, so every check and stage of a mission
applies to it unchanged.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

from stlmission.kernel._types import Vec3
from stlmission.model._checks import FieldError
from stlmission.model.mission import (
    BladeTasks,
    Box,
    Drone,
    Mission,
    PylonTasks,
    Safety,
    SolverSettings,
    Structure,
)

FARM_FORMAT_VERSION = "1.0"
_CLOCK = re.compile(r"^([01]?[0-9]|2[0-3]):([0-5][0-9])$")
_TIME = re.compile(r"^([01]?[0-9]|2[0-3]):([0-5][0-9])(?::([0-5][0-9]))?$")
#: Most turbines in one farm file (each is a site mission; 100 are planned in the tests
#: of the workflow's dry run).
MAX_TURBINES = 1000


def _identifier(name: str, what: str) -> None:
    if not re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name):
        raise FieldError(
            "name", f"Expected {what} to be an identifier (letters, digits, _), got {name!r}."
        )


@dataclass(frozen=True)
class Battery:
    """A drone's battery: flight time per charge and the reserve kept at landing.

    A sortie may last at most :attr:`usable_s` = ``endurance_s - reserve_s`` (take-off to
    the end of its landing hold).
    """

    endurance_s: float
    reserve_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.endurance_s) and self.endurance_s > 0):
            raise FieldError("endurance_s", "Expected endurance_s > 0.")
        if not (math.isfinite(self.reserve_s) and 0 <= self.reserve_s < self.endurance_s):
            raise FieldError("reserve_s", "Expected 0 <= reserve_s < endurance_s.")

    @property
    def usable_s(self) -> float:
        return self.endurance_s - self.reserve_s


@dataclass(frozen=True)
class FarmDrone:
    """A drone of the farm's fleet: its limits, its station and its battery.

    Its pad (launch and landing point, the home of each of its sorties) is the station's
    pad of the same rank among the station's drones (first drone, first pad).
    """

    name: str
    station: str
    max_velocity_mps: Vec3
    max_acceleration_mps2: Vec3
    battery: Battery

    def __post_init__(self) -> None:
        _identifier(self.name, "a drone name")
        for key in ("max_velocity_mps", "max_acceleration_mps2"):
            if not all(math.isfinite(v) and v > 0 for v in getattr(self, key)):
                raise FieldError(key, f"Expected {key} > 0.")

    def drone(self, home_m: Vec3) -> Drone:
        """This drone as a mission's, at ``home_m`` with its usable battery as endurance."""
        return Drone(
            self.name,
            home_m,
            self.max_velocity_mps,
            self.max_acceleration_mps2,
            endurance_s=self.battery.usable_s,
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "station": self.station,
            "max_velocity_mps": list(self.max_velocity_mps),
            "max_acceleration_mps2": list(self.max_acceleration_mps2),
            "battery": {
                "endurance_s": self.battery.endurance_s,
                "reserve_s": self.battery.reserve_s,
            },
        }


@dataclass(frozen=True)
class Station:
    """A ground station (a van): pads where drones take off, land and have their battery
    swapped (``swap_s`` each), by ``capacity`` crews at once."""

    name: str
    pads_m: tuple[Vec3, ...]
    swap_s: float
    capacity: int = 1

    def __post_init__(self) -> None:
        _identifier(self.name, "a station name")
        if not self.pads_m:
            raise FieldError("pads_m", "Expected at least one pad.")
        if not all(math.isfinite(c) for p in self.pads_m for c in p):
            raise FieldError("pads_m", "Expected finite pads_m.")
        if not (math.isfinite(self.swap_s) and self.swap_s >= 0):
            raise FieldError("swap_s", "Expected swap_s >= 0.")
        if self.capacity < 1:
            raise FieldError("capacity", "Expected capacity >= 1.")

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "pads_m": [list(p) for p in self.pads_m],
            "swap_s": self.swap_s,
            "capacity": self.capacity,
        }


@dataclass(frozen=True)
class Tasks:
    """A mission's ``tasks`` section (the farm's template or one turbine's own)."""

    home_half_size_m: float
    home_hold_s: float
    pylon: PylonTasks | None
    blades: BladeTasks | None


@dataclass(frozen=True)
class FarmTurbine:
    """One turbine of the farm: its structure (position, yaw, rotor park and rotation are
    the structure's fields) and its tasks (``None``: the farm's template)."""

    name: str
    structure: Structure
    tasks: Tasks | None = None

    def __post_init__(self) -> None:
        _identifier(self.name, "a turbine name")

    @property
    def position_m(self) -> Vec3:
        return self.structure.position_m


@dataclass(frozen=True)
class DayWindow:
    """The day's working window, in seconds since midnight (``start``/``end`` as HH:MM)."""

    start_s: float
    end_s: float

    def __post_init__(self) -> None:
        if not (0 <= self.start_s < self.end_s <= 86400):
            raise FieldError("end", "Expected 00:00 <= start < end <= 24:00.")

    @property
    def length_s(self) -> float:
        return self.end_s - self.start_s


def clock(seconds: float) -> str:
    """``HH:MM:SS`` of a time of day given in seconds since midnight."""
    s = round(seconds)
    return f"{s // 3600:02d}:{s % 3600 // 60:02d}:{s % 60:02d}"


@dataclass(frozen=True)
class FarmMission:
    """The whole farm's planning problem."""

    name: str
    robustness_threshold: float
    window: DayWindow
    workspace: Box
    stations: tuple[Station, ...]
    fleet: tuple[FarmDrone, ...]
    turbines: tuple[FarmTurbine, ...]
    tasks: Tasks | None
    safety: Safety
    solver: SolverSettings = field(default_factory=SolverSettings)
    #: Sortie time over the planned flight time (take-off to landing) of its tour: the
    #: trajectory optimiser's room to gain robustness.
    sortie_slack: float = 1.1
    #: Folder against which relative mesh paths are resolved (not part of artefacts).
    base_dir: str = field(default=".", compare=False)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.robustness_threshold) and self.robustness_threshold >= 0):
            raise FieldError("robustness_threshold", "Expected robustness_threshold >= 0.")
        if not (math.isfinite(self.sortie_slack) and self.sortie_slack >= 1):
            raise FieldError("sortie_slack", "Expected sortie_slack >= 1.")
        for key in ("stations", "fleet", "turbines"):
            if not getattr(self, key):
                raise FieldError(key, f"Expected at least one entry in {key}.")

    def station(self, name: str) -> Station:
        return next(s for s in self.stations if s.name == name)

    def turbine(self, name: str) -> FarmTurbine:
        return next(t for t in self.turbines if t.name == name)

    def pad_of(self, drone: FarmDrone) -> Vec3:
        """The pad of ``drone``: its rank among its station's drones."""
        rank = [d.name for d in self.fleet if d.station == drone.station].index(drone.name)
        return self.station(drone.station).pads_m[rank]

    def tasks_of(self, turbine: FarmTurbine) -> Tasks:
        tasks = turbine.tasks or self.tasks
        assert tasks is not None  # the loader refuses a turbine without tasks
        return tasks

    def site_mission(
        self,
        turbine: FarmTurbine,
        drones: tuple[FarmDrone, ...] | None = None,
        *,
        horizon_s: float | None = None,
        tasks: Tasks | None = None,
        name: str | None = None,
    ) -> Mission:
        """The ordinary mission of ``turbine``: its structure and tasks (``tasks``
        overrides, e.g. a sortie's share), the farm's workspace, ``drones`` (default: the
        whole fleet) at their pads with their usable battery as endurance, and
        ``horizon_s`` (default: the longest usable battery, on the segment grid)."""
        drones = self.fleet if drones is None else drones
        step = self.solver.segment_time_s
        if horizon_s is None:
            longest = max(d.battery.usable_s for d in drones)
            horizon_s = step * math.floor(longest / step + 1e-9)
        t = tasks or self.tasks_of(turbine)
        return Mission(
            name=name or f"{self.name}_{turbine.name}",
            horizon_s=horizon_s,
            robustness_threshold=self.robustness_threshold,
            workspace=self.workspace,
            fleet=tuple(d.drone(self.pad_of(d)) for d in drones),
            structure=turbine.structure,
            home_half_size_m=t.home_half_size_m,
            home_hold_s=t.home_hold_s,
            pylon=t.pylon,
            blades=t.blades,
            safety=self.safety,
            solver=self.solver,
            base_dir=self.base_dir,
        )

    def to_dict(self) -> dict[str, Any]:
        """The normalised farm, in the layout of the YAML file."""

        def tasks_dict(t: Tasks) -> dict[str, Any]:
            probe = self.site_mission(self.turbines[0], tasks=t, horizon_s=None)
            out: dict[str, Any] = probe.to_dict()["tasks"]
            return out

        turbines = []
        for t in self.turbines:
            entry: dict[str, Any] = {"name": t.name, "structure": t.structure.to_dict()}
            if t.tasks is not None:
                entry["tasks"] = tasks_dict(t.tasks)
            turbines.append(entry)
        probe = self.site_mission(self.turbines[0]).to_dict()
        out: dict[str, Any] = {
            "format_version": FARM_FORMAT_VERSION,
            "name": self.name,
            "robustness_threshold": self.robustness_threshold,
            "window": {
                "start": clock(self.window.start_s)[:5],
                "end": clock(self.window.end_s)[:5],
            },
            "workspace": self.workspace.to_dict(),
            "stations": [s.to_dict() for s in self.stations],
            "fleet": [d.to_dict() for d in self.fleet],
            "turbines": turbines,
            "safety": probe["safety"],
            "solver": probe["solver"],
            "sortie_slack": self.sortie_slack,
        }
        if self.tasks is not None:
            out["tasks"] = tasks_dict(self.tasks)
        return out


@dataclass(frozen=True)
class FarmEvent:
    """What happened, and when (seconds since midnight)."""

    time_s: float
    lost_drone: str | None = None
    late_sortie: str | None = None
    delay_s: float = 0.0

    def __post_init__(self) -> None:
        if (self.lost_drone is None) == (self.late_sortie is None):
            raise ValueError("Expected exactly one of lost_drone or late_sortie.")
        if self.delay_s < 0:
            raise ValueError("Expected delay_s >= 0.")

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {"time_s": self.time_s}
        if self.lost_drone is not None:
            out["lost_drone"] = self.lost_drone
        else:
            out["late_sortie"] = self.late_sortie
            out["delay_s"] = self.delay_s
        return out

    def summary(self) -> str:
        what = (
            f"drone {self.lost_drone} lost"
            if self.lost_drone is not None
            else f"sortie {self.late_sortie} {self.delay_s:.0f} s late"
        )
        return f"{clock(self.time_s)}: {what}"


def is_farm_data(data: Any) -> bool:
    """Whether parsed YAML is a farm file (it has ``turbines``) rather than a mission."""
    return isinstance(data, dict) and "turbines" in data


__all__ = [
    "FARM_FORMAT_VERSION",
    "Battery",
    "DayWindow",
    "FarmDrone",
    "FarmEvent",
    "FarmMission",
    "FarmTurbine",
    "Station",
    "Tasks",
    "clock",
    "is_farm_data",
]
