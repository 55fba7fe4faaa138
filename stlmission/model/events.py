r"""Events: what is known when a plan must be continued, and the event file's parser.

An *event* says what is known at mission time :math:`t_0`: every flying drone's
position and velocity, which tasks are already done, and what happened (a drone is
lost, a drone is delayed, an obstacle box appeared, a pylon task was added).
:func:`stlmission.replanning.replan` continues a plan from it; the scenarios of
:mod:`stlmission.simulation` script the same happenings (:func:`parse_happening`).

Event file (YAML; every field checked, unknown keys are errors)::

    format_version: "1.0"        # optional
    time_s: 40.0                 # t0, mission time in seconds
    states:                      # every drone still flying
      uav1: {position_m: [x, y, z], velocity_mps: [vx, vy, vz]}   # velocity optional (0)
    done_tasks: [pylon_1]        # optional
    happened:                    # optional list
      - {type: lost, drone: uav2}
      - {type: delay, drone: uav1, duration_s: 10.0}
      - {type: obstacle, name: crane, min_m: [..], max_m: [..]}
      - {type: pylon_task, name: pylon_extra, centre_m: [..], half_size_m: 0.25, dwell_s: 3.0}
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from stlmission.kernel._fields import Fields
from stlmission.kernel._files import read_input_text
from stlmission.kernel._yaml import load_yaml
from stlmission.kernel.artefacts.codec import JsonCodec, meta
from stlmission.kernel.errors import EventError, InputError
from stlmission.maths.dynamics import Grid
from stlmission.model.plan import Plan

Vec3 = tuple[float, float, float]

EVENT_FORMAT_VERSION = "1.0"
HAPPENING_TYPES = ("lost", "delay", "obstacle", "pylon_task")

__all__ = [
    "EVENT_FORMAT_VERSION",
    "HAPPENING_TYPES",
    "DelayedDrone",
    "DroneState",
    "Event",
    "Happening",
    "LostDrone",
    "NewObstacle",
    "NewPylon",
    "check_event",
    "check_format_version",
    "event_from_dict",
    "load_event",
    "parse_happening",
    "read_yaml",
    "strictly_inside",
    "vec3",
]


@dataclass(frozen=True)
class DroneState(JsonCodec):
    """A drone's measured state."""

    position_m: Vec3
    velocity_mps: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LostDrone(JsonCodec):
    """The drone is gone (crashed, landed, link lost): it does nothing more."""

    drone: str

    __json_tag__: ClassVar[tuple[str, str]] = ("type", "lost")


@dataclass(frozen=True)
class DelayedDrone(JsonCodec):
    """The drone must hover where it is for ``duration_s`` more seconds."""

    drone: str
    duration_s: float

    __json_tag__: ClassVar[tuple[str, str]] = ("type", "delay")


@dataclass(frozen=True)
class NewObstacle(JsonCodec):
    """An axis-aligned box to avoid from now on (already inflated by any margin)."""

    name: str
    lo: Vec3 = field(metadata=meta(key="min_m"))
    hi: Vec3 = field(metadata=meta(key="max_m"))

    __json_tag__: ClassVar[tuple[str, str]] = ("type", "obstacle")


@dataclass(frozen=True)
class NewPylon(JsonCodec):
    """A new pylon-like task: stay ``dwell_s`` in the cube of half-size ``half_size_m``."""

    name: str
    centre_m: Vec3
    half_size_m: float
    dwell_s: float

    __json_tag__: ClassVar[tuple[str, str]] = ("type", "pylon_task")

    def lo(self) -> Vec3:
        c, h = self.centre_m, self.half_size_m
        return (c[0] - h, c[1] - h, c[2] - h)

    def hi(self) -> Vec3:
        c, h = self.centre_m, self.half_size_m
        return (c[0] + h, c[1] + h, c[2] + h)


Happening = LostDrone | DelayedDrone | NewObstacle | NewPylon


@dataclass(frozen=True)
class Event(JsonCodec):
    """What is known at ``time_s``: see the module docs for the file layout."""

    time_s: float
    states: Mapping[str, DroneState]
    done_tasks: tuple[str, ...] = ()
    happened: tuple[Happening, ...] = ()

    #: The normalised event (its canonical hash is recorded in the provenance) is its
    #: fields and the format version.
    __json_derived__ = ("format_version",)

    @property
    def format_version(self) -> str:
        """The event format this object is written in (:data:`EVENT_FORMAT_VERSION`)."""
        return EVENT_FORMAT_VERSION

    @property
    def lost(self) -> tuple[str, ...]:
        return tuple(h.drone for h in self.happened if isinstance(h, LostDrone))

    @property
    def delays(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for h in self.happened:
            if isinstance(h, DelayedDrone):
                out[h.drone] = max(out.get(h.drone, 0.0), h.duration_s)
        return out

    @property
    def obstacles(self) -> tuple[NewObstacle, ...]:
        return tuple(h for h in self.happened if isinstance(h, NewObstacle))

    @property
    def pylons(self) -> tuple[NewPylon, ...]:
        return tuple(h for h in self.happened if isinstance(h, NewPylon))


def parse_happening(f: Fields, types: tuple[str, ...] = HAPPENING_TYPES) -> Happening:
    """One ``happened``/``events`` item (the caller reads any other keys, then finishes)."""
    kind = f.string("type", choices=types)
    if kind == "lost":
        return LostDrone(f.string("drone"))
    if kind == "delay":
        return DelayedDrone(f.string("drone"), f.number("duration_s", exclusive_minimum=0.0))
    if kind == "obstacle":
        lo, hi = vec3(f.vector("min_m")), vec3(f.vector("max_m"))
        if not all(a < b for a, b in zip(lo, hi)):
            f.fail(f"expected min_m < max_m on every axis, got {list(lo)} and {list(hi)}")
        return NewObstacle(f.string("name"), lo, hi)
    return NewPylon(
        f.string("name"),
        vec3(f.vector("centre_m")),
        f.number("half_size_m", exclusive_minimum=0.0),
        f.number("dwell_s", exclusive_minimum=0.0),
    )


def vec3(values: tuple[float, ...]) -> Vec3:
    """The first three values as a tuple of floats."""
    return (float(values[0]), float(values[1]), float(values[2]))


def read_yaml(path: str | Path, error: type[InputError] = EventError) -> Any:
    """The YAML file ``path``, read and parsed within the limits of
    :mod:`~stlmission.kernel._yaml`."""
    try:
        text = read_input_text(path)
    except error:
        raise
    except InputError as exc:  # keep the event class (exit 2); I/O failures stay exit 5
        raise error(str(exc)) from None
    return load_yaml(text, str(path), error, invalid="not valid YAML")


def check_format_version(f: Fields) -> None:
    """Refuse a ``format_version`` of another major version than :data:`EVENT_FORMAT_VERSION`."""
    if f.has("format_version"):
        version = f.string("format_version")
        if version.split(".")[0] != EVENT_FORMAT_VERSION.split(".")[0]:
            f.fail(
                f"unsupported version {version!r} (reads {EVENT_FORMAT_VERSION})", "format_version"
            )


def event_from_dict(data: Any, source: str) -> Event:
    """Parse an event mapping (from YAML) with path-aware errors.

    The layout is the codec's (``Event.from_dict`` reads what ``Event.to_dict``
    writes, e.g. a plan's ``replan.event``), but a user's file is read here, by hand:
    unknown keys, non-positive durations, ``min_m >= max_m`` and other major versions
    are refused with an :class:`EventError` (exit 2) naming the field, which the
    artefact codec (schema-checked input, unknown keys ignored) does not do.
    """
    f = Fields(data, source, error=EventError)
    check_format_version(f)
    t0 = f.number("time_s", minimum=0.0)
    states: dict[str, DroneState] = {}
    sub = f.sub("states", {})
    for name in sub.data:
        if not isinstance(name, str):
            sub.fail(f"expected drone names as keys, got {name!r}")
        s = sub.sub(name)
        states[name] = DroneState(
            vec3(s.vector("position_m")), vec3(s.vector("velocity_mps", [0.0, 0.0, 0.0]))
        )
        s.finish()
    sub.finish()
    done = f.strings("done_tasks", [])
    happened = []
    for item in f.items("happened", []):
        happened.append(parse_happening(item))
        item.finish()
    f.finish()
    return Event(t0, states, tuple(done), tuple(happened))


def load_event(path: str | Path) -> Event:
    """Read and parse an event YAML file (see the module docs)."""
    return event_from_dict(read_yaml(path), str(path))


def check_event(
    plan: Plan, event: Event, source: str = "<event>", *, grid: Grid | None = None
) -> None:
    """Check that ``event`` fits ``plan``, whose waypoints are ``grid.segment_time_s``
    apart (``None``: the plan's mission's ``SolverSettings.grid``); raise
    :class:`EventError` naming the field."""

    def fail(where: str, message: str) -> None:
        raise EventError(f"{source}: {where}: {message}")

    scene = plan.scene
    mission = scene.mission
    fleet = [d.name for d in plan.drones]
    start = min(d.waypoints.start_time_s for d in plan.drones)
    T = (grid if grid is not None else mission.solver.grid).segment_time_s
    if event.time_s < start - 1e-9:
        fail("time_s", f"{event.time_s:g} s is before the plan's start {start:g} s")
    if event.time_s > mission.horizon_s - T + 1e-9:
        fail(
            "time_s",
            f"{event.time_s:g} s leaves less than one segment ({T:g} s) before the deadline "
            f"horizon_s = {mission.horizon_s:g} s",
        )
    known = ", ".join(fleet)
    for i, h in enumerate(event.happened):
        if isinstance(h, LostDrone | DelayedDrone) and h.drone not in fleet:
            fail(f"happened[{i}].drone", f"unknown drone {h.drone!r} (plan drones: {known})")
    lost = set(event.lost)
    for name in event.states:
        if name not in fleet:
            fail(f"states.{name}", f"unknown drone {name!r} (plan drones: {known})")
    for name in fleet:
        if name not in lost and name not in event.states:
            fail("states", f"no state for drone {name!r}, which is not lost")
    for name in event.delays:
        if name in lost:
            fail("happened", f"drone {name!r} is both lost and delayed")
    tasks = scene.task_names
    for i, name in enumerate(event.done_tasks):
        if name not in tasks:
            fail(f"done_tasks[{i}]", f"unknown or already finished task {name!r}")
    regions = {o.name for o in scene.obstacles} | set(tasks) | set(fleet)
    ws = mission.workspace
    for i, h in enumerate(event.happened):
        if isinstance(h, NewObstacle | NewPylon):
            if h.name in regions:
                fail(f"happened[{i}].name", f"name {h.name!r} is already used")
            regions.add(h.name)
        if isinstance(h, NewObstacle):
            for name, s in event.states.items():
                if name not in lost and strictly_inside(s.position_m, h.lo, h.hi):
                    fail(f"happened[{i}]", f"obstacle {h.name!r} contains drone {name!r}")
            for d in mission.fleet:
                if d.name not in lost and strictly_inside(d.home_m, h.lo, h.hi):
                    fail(f"happened[{i}]", f"obstacle {h.name!r} contains the home of {d.name!r}")
        if isinstance(h, NewPylon):
            if not (ws.contains(h.lo()) and ws.contains(h.hi())):
                fail(f"happened[{i}]", f"task {h.name!r} is not inside the workspace")
            if h.dwell_s >= mission.horizon_s:
                fail(f"happened[{i}].dwell_s", "expected a dwell shorter than the horizon")


def strictly_inside(p: Any, lo: Any, hi: Any, margin: float = 0.0) -> bool:
    """Whether the point ``p`` lies inside the box ``[lo, hi]`` shrunk by ``margin``."""
    return all(a + margin < x < b - margin for x, a, b in zip(p, lo, hi))
