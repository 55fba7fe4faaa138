"""The scenario file format of ``stlmission simulate`` (see :mod:`stlmission.simulation`)."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, ClassVar

from stlmission.kernel._fields import Fields
from stlmission.kernel._types import Vec3
from stlmission.kernel.artefacts.codec import JsonCodec, meta
from stlmission.kernel.errors import ScenarioError
from stlmission.model.events import (
    DelayedDrone,
    Happening,
    LostDrone,
    NewObstacle,
    NewPylon,
    check_format_version,
    parse_happening,
    read_yaml,
)
from stlmission.model.plan import Plan
from stlmission.replanning import ReplanSettings

Progress = Callable[[str], None]


# ------------------------------------------------------------------------ scenario


@dataclass(frozen=True)
class Tracking(JsonCodec):
    """PD tracking gains as a second-order system (see the module docs)."""

    natural_frequency_radps: float = 2.0
    damping_ratio: float = 0.9

    @property
    def kp(self) -> float:
        return self.natural_frequency_radps**2

    @property
    def kd(self) -> float:
        return 2.0 * self.damping_ratio * self.natural_frequency_radps


@dataclass(frozen=True)
class Wind(JsonCodec):
    """Mean wind acceleration and Ornstein–Uhlenbeck gusts (see the module docs)."""

    mean_mps2: Vec3 = (0.0, 0.0, 0.0)
    gust_std_mps2: Vec3 = (0.0, 0.0, 0.0)
    correlation_time_s: float = 3.0


@dataclass(frozen=True)
class Triggers(JsonCodec):
    """When to replan (see the module docs); ``None`` means the documented default."""

    delay_s: float = 2.0
    robustness_below_m: float | None = None
    monitor_period_s: float | None = None
    min_interval_s: float = 5.0
    max_replans: int = 5
    latency_s: float | None = None


@dataclass(frozen=True)
class Gust(JsonCodec):
    """For ``duration_s``, the wind's mean and gust standard deviation become these."""

    duration_s: float
    mean_mps2: Vec3
    std_mps2: Vec3

    #: The event's ``type`` in a scenario file, written before its fields.
    __json_tag__: ClassVar[tuple[str, str]] = ("type", "gust")


@dataclass(frozen=True)
class ObstacleOnPath(JsonCodec):
    """A cube of half-size ``half_size_m`` centred where ``drone``'s current plan puts it
    at ``at_time_s``: an obstacle scenario that stays on the path whatever the plan. If
    that would put the box on the drone itself (closer than ζ to where it is when the
    box appears, e.g. hovering for a task until then), it goes to the first later point
    of the path that is not, so that it is always *ahead* of the drone."""

    name: str
    drone: str
    at_time_s: float
    half_size_m: float

    #: The event's ``type`` in a scenario file.
    __json_tag__: ClassVar[tuple[str, str]] = ("type", "obstacle_on_path")


@dataclass(frozen=True)
class ScriptedEvent(JsonCodec):
    """Something that happens at ``time_s`` during the simulation (in a file, the
    happening's keys and ``type`` beside ``time_s``)."""

    time_s: float
    what: Happening | Gust | ObstacleOnPath = field(metadata=meta(inline=True))


@dataclass(frozen=True)
class Scenario(JsonCodec):
    """A simulation scenario (see the module docs for the file layout)."""

    name: str
    mission: str | None = None
    description: str = ""
    seed: int = 0
    step_s: float | None = None
    tracking: Tracking = field(default_factory=Tracking)
    wind: Wind = field(default_factory=Wind)
    triggers: Triggers = field(default_factory=Triggers)
    replan: ReplanSettings = field(default_factory=ReplanSettings)
    events: tuple[ScriptedEvent, ...] = ()


def _vec3(values: tuple[float, ...]) -> Vec3:
    return (float(values[0]), float(values[1]), float(values[2]))


def scenario_from_dict(data: Any, source: str) -> Scenario:
    """Parse a scenario mapping (from YAML) with path-aware one-line errors."""
    f = Fields(data, source, error=ScenarioError)
    check_format_version(f)
    name = f.string("name")
    mission = f.string("mission") if f.has("mission") else None
    description = f.string("description") if f.has("description") else ""
    seed = f.integer("seed", 0, minimum=0)
    step = f.optional_number("step_s", exclusive_minimum=0.0)
    t = f.sub("tracking", {})
    tracking = Tracking(
        t.number("natural_frequency_radps", 2.0, exclusive_minimum=0.0),
        t.number("damping_ratio", 0.9, exclusive_minimum=0.0),
    )
    t.finish()
    w = f.sub("wind", {})
    wind = Wind(
        _vec3(w.vector("mean_mps2", [0.0, 0.0, 0.0])),
        _vec3(w.vector("gust_std_mps2", [0.0, 0.0, 0.0], minimum=0.0)),
        w.number("correlation_time_s", 3.0, exclusive_minimum=0.0),
    )
    w.finish()
    g = f.sub("triggers", {})
    latency = g.optional_number("latency_s", minimum=0.0)
    triggers = Triggers(
        g.number("delay_s", 2.0, minimum=0.0),
        g.optional_number("robustness_below_m"),
        g.optional_number("monitor_period_s", exclusive_minimum=0.0),
        g.number("min_interval_s", 5.0, minimum=0.0),
        g.integer("max_replans", 5, minimum=0),
        latency,
    )
    g.finish()
    r = f.sub("replan", {})
    defaults = ReplanSettings()
    replan = ReplanSettings(
        r.integer("max_iterations", defaults.max_iterations, minimum=1),
        r.number("tolerance", defaults.tolerance, exclusive_minimum=0.0),
        r.integer("max_rounds", defaults.max_rounds, minimum=1),
        r.number("prune_fraction", defaults.prune_fraction, exclusive_minimum=0.0),
    )
    r.finish()
    events = []
    for item in f.items("events", []):
        when = item.number("time_s", minimum=0.0)
        what: Happening | Gust | ObstacleOnPath
        if item.data.get("type") == "obstacle_on_path":
            item.string("type")
            what = ObstacleOnPath(
                item.string("name"),
                item.string("drone"),
                item.number("at_time_s", minimum=0.0),
                item.number("half_size_m", exclusive_minimum=0.0),
            )
            if what.at_time_s <= when:
                item.fail(f"expected a time after time_s = {when:g} s", "at_time_s")
        elif item.data.get("type") == "gust":
            item.string("type")
            what = Gust(
                item.number("duration_s", exclusive_minimum=0.0),
                _vec3(item.vector("mean_mps2", [0.0, 0.0, 0.0])),
                _vec3(item.vector("std_mps2", [0.0, 0.0, 0.0], minimum=0.0)),
            )
        else:
            what = parse_happening(
                item, ("lost", "delay", "obstacle", "obstacle_on_path", "pylon_task", "gust")
            )
        item.finish()
        events.append(ScriptedEvent(when, what))
    f.finish()
    events.sort(key=lambda e: e.time_s)
    return Scenario(
        name, mission, description, seed, step, tracking, wind, triggers, replan, tuple(events)
    )


def load_scenario(path: str | Path) -> Scenario:
    """Read and parse a scenario YAML file (see the module docs)."""
    return scenario_from_dict(read_yaml(path, ScenarioError), str(path))


def check_scenario(plan: Plan, scenario: Scenario, source: str = "<scenario>") -> float:
    """Check ``scenario`` against ``plan``; return the integration step in seconds."""

    def fail(where: str, message: str) -> None:
        raise ScenarioError(f"{source}: {where}: {message}")

    mission = plan.scene.mission
    if scenario.mission is not None and scenario.mission != mission.name:
        fail("mission", f"written for mission {scenario.mission!r}, the plan is {mission.name!r}")
    dt = plan.sample_period_s
    step = scenario.step_s if scenario.step_s is not None else dt / math.ceil(dt / 0.05 - 1e-9)
    ratio = dt / step
    if abs(ratio - round(ratio)) > 1e-6:
        fail("step_s", f"expected a divisor of sample_period_s = {dt:g} s, got {step:g}")
    names = [d.name for d in plan.drones]
    seen_names = {o.name for o in plan.scene.obstacles} | set(plan.scene.task_names) | set(names)
    lost: set[str] = set()
    for i, e in enumerate(scenario.events):
        where = f"events[{i}]"
        if e.time_s > mission.horizon_s:
            fail(f"{where}.time_s", f"{e.time_s:g} s is after horizon_s = {mission.horizon_s:g} s")
        what = e.what
        if isinstance(what, LostDrone | DelayedDrone | ObstacleOnPath):
            if what.drone not in names:
                fail(f"{where}.drone", f"unknown drone {what.drone!r} (drones: {', '.join(names)})")
            if what.drone in lost:
                fail(f"{where}.drone", f"drone {what.drone!r} is already lost")
            if isinstance(what, LostDrone):
                lost.add(what.drone)
        if isinstance(what, NewObstacle | NewPylon | ObstacleOnPath):
            if what.name in seen_names:
                fail(f"{where}.name", f"name {what.name!r} is already used")
            seen_names.add(what.name)
        if isinstance(what, NewPylon):
            ws = mission.workspace
            if not (ws.contains(what.lo()) and ws.contains(what.hi())):
                fail(where, f"task {what.name!r} is not inside the workspace")
    return step
