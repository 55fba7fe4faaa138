r"""Closed-loop execution of a plan on a disturbed model, with online monitoring and
event-triggered replanning (``stlmission simulate``).

Tracking model
--------------
Each drone tracks its reference :math:`(p_r, v_r, a_r)(t)` (the plan's motion
primitives) per axis with a PD law and feed-forward, saturated at the drone's
acceleration limit, under a wind-like acceleration disturbance :math:`w`:

.. math::

    u &= a_r + \omega^2 (p_r - p) + 2\zeta\omega (v_r - v), \\
    \ddot p &= \operatorname{sat}_{[-a_{max}, a_{max}]}(u) + w,

with natural frequency :math:`\omega` (``natural_frequency_radps``) and damping
:math:`\zeta` (``damping_ratio``). It is integrated with step :math:`h` (``step_s``) by
:math:`v^+ = v + h\ddot p,\; p^+ = p + h v + \tfrac12 h^2 \ddot p`, with the
feed-forward :math:`a_r` taken at the middle of the step. Without
disturbance and saturation the tracking error :math:`e = p - p_r` obeys
:math:`\ddot e + 2\zeta\omega\dot e + \omega^2 e = 0`, which is what the monitor uses to
predict the future.

Disturbance
-----------
:math:`w = \bar w(t) + g`, where :math:`\bar w` is the mean wind acceleration
(``mean_mps2``) and :math:`g` per axis an Ornstein–Uhlenbeck gust with stationary
standard deviation :math:`\sigma` (``gust_std_mps2``) and correlation time
:math:`\tau` (``correlation_time_s``), sampled exactly on the step grid:

.. math::

    g_{k+1} = \phi\, g_k + \sigma \sqrt{1 - \phi^2}\; \xi_k, \qquad
    \phi = e^{-h/\tau}, \quad \xi_k \sim \mathcal N(0, I),

from a seeded ``numpy.random.Generator`` (PCG64). Every drone draws its :math:`\xi_k`
at every step, lost or not, so a run with and without replanning sees the same wind.
A ``gust`` event replaces :math:`\bar w` and :math:`\sigma` for its duration.

Monitoring and triggers
-----------------------
Every ``monitor_period_s`` (on the sample grid) the *predicted robustness*
:math:`\hat\rho` of the current plan is computed: the plan's own formula (its
remaining-horizon spec from its start :math:`t_p`, plus "stay out" of every obstacle
that appeared since, from its appearance) on the trace made of the flown samples up to
now and, after now, the reference plus the predicted error
:math:`e(t) = [1\;0]\, e^{A (t - t_c)} [e; \dot e](t_c)`,
:math:`A = \begin{bmatrix}0 & 1\\ -\omega^2 & -2\zeta\omega\end{bmatrix}` (a held drone
stays where it is until its delay ends). A replan is triggered when

* a drone is lost (``lost`` event), or a task is added (``pylon_task`` event): at once;
* a drone has been held by a delay for more than ``delay_s``;
* :math:`\hat\rho < \zeta_{trig}` (``robustness_below_m``, default the mission's ζ),
  at most once every ``min_interval_s``;

and at most ``max_replans`` times. The replan (:func:`stlmission.replan.replan`) is
computed from the state predicted ``latency_s`` ahead, rounded up to the segment grid
(:math:`t_r`); the drones follow the old plan until :math:`t_r`, then the new one.
Done tasks are those whose clause holds on the samples flown so far. With
``replanning`` off, triggers are still recorded but nothing is done.

Final robustness
----------------
The exact robustness of the *flown* trace (samples every ``sample_period_s`` from the
first plan's start :math:`t_s` to :math:`T_N`) for the conjunction of:

* every clause of the original mission formula (``build_spec`` of the first plan's
  scene), except that a drone lost at :math:`t_l` has its workspace, obstacle and
  separation clauses over :math:`[t_s, t_l]` only and no home clause, and tasks declared
  impossible by a replan are left out;
* for each obstacle that appeared at :math:`t_o`, "every drone out of it" over
  :math:`[t_o, T_N]` (or until the drone was lost);
* for each task added at :math:`t_a` (and not impossible), "some drone does it"
  within :math:`[t_a, T_N - T_{ins}]`.

A lost drone's samples after :math:`t_l` are put far outside the workspace, so it can
fulfil nothing after it was lost. ``final.satisfied`` is this robustness ``>= 0``.

Scenario file (YAML; every field checked, unknown keys are errors)::

    format_version: "1.0"              # optional
    name: lost_drone                   # required
    mission: mockup_2uav               # optional: refuse plans of another mission
    description: "..."                 # optional
    seed: 1                            # default seed (--seed overrides)
    step_s: 0.05                       # integration step; divides sample_period_s
    tracking: {natural_frequency_radps: 2.0, damping_ratio: 0.9}
    wind: {mean_mps2: [0, 0, 0], gust_std_mps2: [0.05, 0.05, 0.02], correlation_time_s: 3.0}
    triggers:
      delay_s: 2.0                     # replan when a drone is held longer than this
      robustness_below_m: 0.05         # default: the mission's robustness_threshold
      monitor_period_s: 2.0            # default: two segments
      min_interval_s: 5.0              # between robustness-triggered replans
      max_replans: 5
      latency_s: 1.0                   # default: one segment
    replan: {max_iterations: 300, tolerance: 1.0e-4, max_rounds: 2, prune_fraction: 0.04}
    events:                            # the replan event items, with a time
      - {time_s: 20, type: lost, drone: uav2}
      - {time_s: 20, type: delay, drone: uav1, duration_s: 15}
      - {time_s: 20, type: obstacle, name: crane, min_m: [..], max_m: [..]}
      - {time_s: 20, type: obstacle_on_path, name: crane, drone: uav1, at_time_s: 24,
         half_size_m: 0.2}            # a cube where uav1's current plan is at 24 s
      - {time_s: 20, type: pylon_task, name: extra, centre_m: [..], half_size_m: 0.25, dwell_s: 3}
      - {time_s: 20, type: gust, duration_s: 10, mean_mps2: [..], std_mps2: [..]}
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from stlmission._fields import Fields
from stlmission.replan import (
    DelayedDrone,
    DroneState,
    Event,
    EventError,
    Happening,
    LostDrone,
    NewObstacle,
    NewPylon,
    ReplanSettings,
    check_format_version,
    parse_happening,
    read_yaml,
)

if TYPE_CHECKING:
    from stlmission.plan import Plan
    from stlmission.scene import Scene
    from stlmission.spec import MissionSpec
    from stlmission.stl import Environment, Formula

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]
Progress = Callable[[str], None]

#: Where a lost drone's samples are put after its loss, beyond the workspace (metres).
LOST_OFFSET_M = 1.0e4


class ScenarioError(EventError):
    """A scenario file is malformed or does not fit the plan."""


# ------------------------------------------------------------------------ scenario


@dataclass(frozen=True)
class Tracking:
    """PD tracking gains as a second-order system (see the module docs)."""

    natural_frequency_radps: float = 2.0
    damping_ratio: float = 0.9

    @property
    def kp(self) -> float:
        return self.natural_frequency_radps**2

    @property
    def kd(self) -> float:
        return 2.0 * self.damping_ratio * self.natural_frequency_radps

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Wind:
    """Mean wind acceleration and Ornstein–Uhlenbeck gusts (see the module docs)."""

    mean_mps2: Vec3 = (0.0, 0.0, 0.0)
    gust_std_mps2: Vec3 = (0.0, 0.0, 0.0)
    correlation_time_s: float = 3.0

    def to_dict(self) -> dict[str, Any]:
        return {
            "mean_mps2": list(self.mean_mps2),
            "gust_std_mps2": list(self.gust_std_mps2),
            "correlation_time_s": self.correlation_time_s,
        }


@dataclass(frozen=True)
class Triggers:
    """When to replan (see the module docs); ``None`` means the documented default."""

    delay_s: float = 2.0
    robustness_below_m: float | None = None
    monitor_period_s: float | None = None
    min_interval_s: float = 5.0
    max_replans: int = 5
    latency_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class Gust:
    """For ``duration_s``, the wind's mean and gust standard deviation become these."""

    duration_s: float
    mean_mps2: Vec3
    std_mps2: Vec3

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "gust",
            "duration_s": self.duration_s,
            "mean_mps2": list(self.mean_mps2),
            "std_mps2": list(self.std_mps2),
        }


@dataclass(frozen=True)
class ObstacleOnPath:
    """A cube of half-size ``half_size_m`` centred where ``drone``'s current plan puts it
    at ``at_time_s``: an obstacle scenario that stays on the path whatever the plan."""

    name: str
    drone: str
    at_time_s: float
    half_size_m: float

    def to_dict(self) -> dict[str, Any]:
        return {
            "type": "obstacle_on_path",
            "name": self.name,
            "drone": self.drone,
            "at_time_s": self.at_time_s,
            "half_size_m": self.half_size_m,
        }


@dataclass(frozen=True)
class ScriptedEvent:
    """Something that happens at ``time_s`` during the simulation."""

    time_s: float
    what: Happening | Gust | ObstacleOnPath

    def to_dict(self) -> dict[str, Any]:
        return {"time_s": self.time_s, **self.what.to_dict()}


@dataclass(frozen=True)
class Scenario:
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

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "mission": self.mission,
            "description": self.description,
            "seed": self.seed,
            "step_s": self.step_s,
            "tracking": self.tracking.to_dict(),
            "wind": self.wind.to_dict(),
            "triggers": self.triggers.to_dict(),
            "replan": dataclasses.asdict(self.replan),
            "events": [e.to_dict() for e in self.events],
        }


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


# ---------------------------------------------------------------------- the result


@dataclass(frozen=True)
class TriggerRecord:
    time_s: float
    reason: str
    drone: str | None
    detail: str
    predicted_robustness: float | None
    acted: bool

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


@dataclass(frozen=True, eq=False)
class ReplanRecord:
    trigger_time_s: float
    start_time_s: float
    reason: str
    robustness_before: float | None
    robustness_after: float | None
    satisfied: bool
    done_tasks: tuple[str, ...]
    lost_drones: tuple[str, ...]
    impossible_tasks: dict[str, str]
    error: str | None
    plan: Plan | None
    wall_s: float
    superseded: bool = False

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "trigger_time_s": self.trigger_time_s,
            "start_time_s": self.start_time_s,
            "reason": self.reason,
            "robustness_before": self.robustness_before,
            "robustness_after": self.robustness_after,
            "satisfied": self.satisfied,
            "done_tasks": list(self.done_tasks),
            "lost_drones": list(self.lost_drones),
            "impossible_tasks": [
                {"task": k, "reason": v} for k, v in self.impossible_tasks.items()
            ],
            "error": self.error,
            "superseded": self.superseded,
            "windows": [],
            "drones": [],
        }
        if self.plan is not None:
            out["windows"] = [w.to_dict() for w in self.plan.windows]
            out["drones"] = [
                {"name": d.name, "waypoints": d.waypoints.to_dict()} for d in self.plan.drones
            ]
        return out


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What ``simulate`` produced: the body of ``sim.json`` (see :meth:`to_dict`)."""

    mission: str
    scenario: Scenario
    seed: int
    replanning: bool
    step_s: float
    sample_period_s: float
    times: FloatArray
    positions: dict[str, FloatArray]
    velocities: dict[str, FloatArray]
    lost_at: dict[str, float]
    events: tuple[ScriptedEvent, ...]
    triggers: tuple[TriggerRecord, ...]
    replans: tuple[ReplanRecord, ...]
    final_robustness: float
    final_clauses: tuple[tuple[str, float], ...]
    excluded_tasks: tuple[str, ...]
    timings: dict[str, float]

    @property
    def satisfied(self) -> bool:
        return self.final_robustness >= 0.0

    def summary(self) -> str:
        done = [r for r in self.replans if r.error is None]
        times = ", ".join(f"{r.wall_s:.2f}" for r in done)
        verdict = "satisfied" if self.satisfied else "NOT satisfied"
        worst = min(self.final_clauses, key=lambda c: c[1]) if self.final_clauses else None
        tail = f"; worst clause {worst[0]} ({worst[1]:.4g})" if worst and not self.satisfied else ""
        excluded = (
            f"; excluded as impossible: {', '.join(self.excluded_tasks)}"
            if self.excluded_tasks
            else ""
        )
        return (
            f"simulation {self.scenario.name!r} (seed {self.seed}, replanning "
            f"{'on' if self.replanning else 'off'}): flown trace {verdict}, robustness "
            f"{self.final_robustness:.4g}; {len(self.triggers)} triggers, {len(done)} replans"
            + (f" ({times} s)" if done else "")
            + excluded
            + tail
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "mission": self.mission,
            "scenario": self.scenario.to_dict(),
            "seed": self.seed,
            "replanning": self.replanning,
            "step_s": self.step_s,
            "sample_period_s": self.sample_period_s,
            "drones": [
                {
                    "name": name,
                    "lost_at_s": self.lost_at.get(name),
                    "samples": {
                        "t": self.times,
                        "p": self.positions[name],
                        "v": self.velocities[name],
                    },
                }
                for name in self.positions
            ],
            "events": [e.to_dict() for e in self.events],
            "triggers": [t.to_dict() for t in self.triggers],
            "replans": [r.to_dict() for r in self.replans],
            "final": {
                "robustness": self.final_robustness,
                "satisfied": self.satisfied,
                "evaluated": FINAL_DESCRIPTION,
                "excluded_tasks": list(self.excluded_tasks),
                "clauses": [{"name": n, "robustness": v} for n, v in self.final_clauses],
            },
            "timings": self.timings,
        }


FINAL_DESCRIPTION = (
    "exact robustness, on the flown samples every sample_period_s from the first plan's "
    "start to horizon_s, of the mission formula with: a lost drone's workspace, obstacle "
    "and separation clauses only until it was lost and no home clause; tasks declared "
    "impossible by a replan left out; 'out of' every new obstacle from its appearance; "
    "every added task within [its addition, horizon_s - dwell_s]; a lost drone's samples "
    "after its loss far outside the workspace"
)


# ------------------------------------------------------------------ the simulation


def _error_propagator(tracking: Tracking, dt: float) -> FloatArray:
    """exp(A dt) of the error dynamics e'' + kd e' + kp e = 0, state (e, e')."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-tracking.kp, -tracking.kd]])
    return np.asarray(expm(A * dt), dtype=float)


class _Reference:
    """A plan's reference for one drone, evaluated once on the step grid."""

    def __init__(self, plan: Plan, name: str, times: FloatArray, step: float) -> None:
        wp = plan.drone(name).waypoints
        samples = wp.evaluate(times)
        self.p, self.v = samples.p, samples.v
        # The feed-forward acts over the whole step: taken at its middle, the integrator
        # follows the reference to second order (0.1 mm on the mock-up) instead of first.
        self.a = wp.evaluate(times + 0.5 * step).a


class _Simulation:
    def __init__(
        self,
        plan: Plan,
        scenario: Scenario,
        seed: int,
        replanning: bool,
        step: float,
        progress: Progress | None,
    ) -> None:
        self.plan0 = plan
        self.scenario = scenario
        self.replanning = replanning
        self.progress = progress
        self.h = step
        mission = plan.scene.mission
        self.mission = mission
        self.T = mission.solver.segment_time_s
        self.dt = plan.sample_period_s
        self.m = round(self.dt / step)
        self.t_start = min(d.waypoints.start_time_s for d in plan.drones)
        self.k_start = round(self.t_start / step)
        self.K = round(mission.horizon_s / step)
        self.names = [d.name for d in plan.drones]
        self.index = {n: i for i, n in enumerate(self.names)}
        D = len(self.names)
        self.amax = np.asarray([d.limits.max_acceleration_mps2 for d in plan.drones])
        self.rng = np.random.Generator(np.random.PCG64(seed))
        self.gust = np.zeros((D, 3))
        first = [d.waypoints.evaluate(np.array([self.t_start])) for d in plan.drones]
        self.p = np.array([s.p[0] for s in first])
        self.v = np.array([s.v[0] for s in first])
        self.samples_p: list[FloatArray] = []
        self.samples_v: list[FloatArray] = []
        self.lost_at: dict[str, float] = {}
        self.hold: dict[str, tuple[float, float, FloatArray]] = {}
        self.delay_triggered: set[str] = set()
        self.obstacles: list[tuple[NewObstacle, float]] = []
        self.pylons: list[tuple[NewPylon, float]] = []
        self.gusts: list[tuple[Gust, float]] = []
        self.impossible: dict[str, str] = {}
        self.fired: list[ScriptedEvent] = []
        self.triggers: list[TriggerRecord] = []
        self.replans: list[ReplanRecord] = []
        self.last_replan_s = -math.inf
        self.pending: tuple[float, Plan] | None = None
        self.force_monitor = False
        # Robustness triggers fire on a downward crossing of the threshold (or again
        # under a new plan), not at every check while it stays below.
        self.monitor_armed = True
        self.phi = _error_propagator(scenario.tracking, self.dt)
        trig = scenario.triggers
        self.threshold = (
            trig.robustness_below_m
            if trig.robustness_below_m is not None
            else mission.robustness_threshold
        )
        period = trig.monitor_period_s if trig.monitor_period_s is not None else 2 * self.T
        self.monitor_every = max(1, round(period / self.dt)) * self.m
        self.latency = trig.latency_s if trig.latency_s is not None else self.T
        self._install(plan)

    # ------------------------------------------------------------------ plans
    def _install(self, plan: Plan) -> None:
        self.monitor_armed = True
        self.plan = plan
        self.t_plan = min(d.waypoints.start_time_s for d in plan.drones)
        k_plan = round(self.t_plan / self.h)
        times: FloatArray = self.h * np.arange(k_plan, self.K + 1, dtype=float)
        self.ref = {d.name: _Reference(plan, d.name, times, self.h) for d in plan.drones}
        self.ref_k0 = k_plan
        self._monitor_cache: tuple[int, int, MissionSpec, Formula, Environment] | None = None

    def _reference(self, name: str, k: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        r = self.ref[name]
        i = min(max(k - self.ref_k0, 0), r.p.shape[0] - 1)
        return r.p[i], r.v[i], r.a[i]

    # --------------------------------------------------------------- traces
    def _flown(self, upto: int | None = None, far: bool = True) -> tuple[FloatArray, FloatArray]:
        """Flown samples (n, D, 3) from the first plan's start; lost drones padded."""
        P = np.array(self.samples_p[:upto])
        V = np.array(self.samples_v[:upto])
        if far:
            times = self.t_start + self.dt * np.arange(P.shape[0])
            for name, t_lost in self.lost_at.items():
                after = times > t_lost + 1e-9
                P[after, self.index[name]] = np.asarray(self.mission.workspace.hi) + LOST_OFFSET_M
                V[after, self.index[name]] = 0.0
        return P, V

    def _trace(self, P: FloatArray, V: FloatArray, t0: float, names: list[str]) -> Any:
        from stlmission.stl import Trace

        return Trace(
            self.dt,
            {n: P[:, self.index[n]] for n in names},
            {n: V[:, self.index[n]] for n in names},
            t0,
        )

    # --------------------------------------------------------------- monitoring
    def _monitor_formula(self) -> tuple[MissionSpec, Formula, Environment]:
        key = (len(self.obstacles), len(self.pylons))
        if self._monitor_cache is not None and self._monitor_cache[:2] == key:
            return self._monitor_cache[2:]
        from stlmission.spec import build_spec

        spec = build_spec(self.plan.scene, self.t_plan)
        names = [d.name for d in self.plan.drones]
        known = {o.name for o in self.plan.scene.obstacles}
        extra = _new_region_clauses(
            self.plan.scene,
            [(o, t) for o, t in self.obstacles if o.name not in known],
            [(p, t) for p, t in self.pylons if p.name not in self.plan.scene.task_names],
            self.t_plan,
            {n: self.mission.horizon_s for n in names},
            names,
            self.impossible,
        )
        from stlmission.stl import And

        formula = And(tuple(c.formula for c in spec.clauses) + tuple(f for _, f in extra))
        env = _environment(self.plan.scene, self.obstacles, self.pylons)
        self._monitor_cache = (*key, spec, formula, env)
        return spec, formula, env

    def predicted_robustness(self, k: int) -> float:
        """ρ̂ of the current plan at step k (k on the sample grid), see the module docs."""
        from stlmission.stl import robustness

        _, formula, env = self._monitor_formula()
        P, V = self._flown(far=False)
        i_plan = round((self.t_plan - self.t_start) / self.dt)
        P, V = P[i_plan:], V[i_plan:]
        n_plan = self.plan.drones[0].waypoints.sample(self.dt).t.size
        future = n_plan - P.shape[0]
        names = [d.name for d in self.plan.drones]
        if future > 0:
            t_last = self.t_plan + self.dt * (P.shape[0] - 1)
            times = t_last + self.dt * np.arange(1, future + 1)
            extra_p = np.zeros((future, len(self.names), 3))
            extra_v = np.zeros((future, len(self.names), 3))
            for name in names:
                i = self.index[name]
                if name in self.lost_at:
                    extra_p[:, i] = self.p[i]
                    continue
                extra_p[:, i], extra_v[:, i] = self._predict(name, k, times)
            P = np.concatenate([P, extra_p])
            V = np.concatenate([V, extra_v])
        trace = self._trace(P, V, self.t_plan, names)
        return float(robustness(formula, trace, env))

    def done_tasks(self) -> tuple[str, ...]:
        """Tasks of the current plan (or added since) whose clause holds on the flown part."""
        from stlmission.stl import Eventually, horizon_samples, robustness_signal

        spec, _, env = self._monitor_formula()
        P, V = self._flown()
        i_plan = round((self.t_plan - self.t_start) / self.dt)
        names = [d.name for d in self.plan.drones]
        trace = self._trace(P[i_plan:], V[i_plan:], self.t_plan, names)
        formulas: list[tuple[str, Formula]] = []
        for c in spec.clauses:
            if c.kind in ("pylon", "scan") and isinstance(c.formula, Eventually):
                formulas.append((c.name, c.formula.child))
        for p, _ in self.pylons:
            if p.name not in self.plan.scene.task_names:
                formulas.append((p.name, _pylon_visit(p, names)))
        done = []
        for name, visit in formulas:
            if horizon_samples(visit, self.dt) > trace.n_samples - 1:
                continue
            if float(np.max(robustness_signal(visit, trace, env))) >= 0.0:
                done.append(name)
        return tuple(sorted(done))

    # ------------------------------------------------------------------ replans
    def trigger(
        self, k: int, reason: str, drone: str | None, detail: str, rho: float | None
    ) -> None:
        t = k * self.h
        trig = self.scenario.triggers
        # Losing a drone, a new task or a delay cannot wait for a pending replan, which
        # did not know about them: it is superseded.
        mandatory = reason != "robustness"
        acted = (
            self.replanning
            and (self.pending is None or mandatory)
            and len([r for r in self.replans if r.error is None and not r.superseded])
            < trig.max_replans
        )
        t_r = self.T * math.ceil((t + self.latency) / self.T - 1e-9)
        if t_r > self.mission.horizon_s - self.T + 1e-9:
            acted = False
            detail += "; too late to replan"
        if rho is None and self.pending is None and (k - self.k_start) % self.m == 0:
            rho = self.predicted_robustness(k)
        self.triggers.append(TriggerRecord(t, reason, drone, detail, rho, acted))
        if self.progress:
            self.progress(
                f"t = {t:g} s: trigger {reason} ({detail})" + ("" if acted else ", not acted on")
            )
        if not acted:
            return
        if self.pending is not None:
            self.pending = None
            self.replans[-1] = dataclasses.replace(self.replans[-1], superseded=True)
        self._replan(k, t_r, reason, rho)

    def _predict(self, name: str, k: int, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted positions and velocities at ``times`` (> now): the reference plus
        the free response of the tracking error (module docs); a held drone stays put
        until its delay ends and then starts from rest."""
        from scipy.linalg import expm

        i = self.index[name]
        t_now = k * self.h
        wp = self.plan.drone(name).waypoints
        start_t, p0, v0 = t_now, self.p[i], self.v[i]
        held = self.hold.get(name)
        if held is not None and held[1] > t_now:
            start_t, p0, v0 = held[1], held[2], np.zeros(3)
        r0 = wp.evaluate(np.array([start_t]))
        state = np.stack([p0 - r0.p[0], v0 - r0.v[0]])
        ref = wp.evaluate(times)
        A = np.array([[0.0, 1.0], [-self.scenario.tracking.kp, -self.scenario.tracking.kd]])
        P = np.empty((len(times), 3))
        V = np.empty((len(times), 3))
        previous = start_t
        for j, t in enumerate(times):
            if t <= start_t + 1e-9:
                P[j], V[j] = p0, v0
                continue
            gap = t - previous
            propagator = self.phi if abs(gap - self.dt) < 1e-9 else np.asarray(expm(A * gap))
            state = propagator @ state
            previous = t
            P[j], V[j] = ref.p[j] + state[0], ref.v[j] + state[1]
        return P, V

    def _replan(self, k: int, t_r: float, reason: str, rho: float | None) -> None:
        from stlmission.errors import StlMissionError
        from stlmission.replan import replan

        t = k * self.h
        names = [d.name for d in self.plan.drones]
        lost = tuple(n for n in names if n in self.lost_at)
        states = {}
        for name in names:
            if name in lost:
                continue
            held = self.hold.get(name)
            if held is not None and held[1] > t_r:
                p, v = held[2], np.zeros(3)
            elif t_r <= t + 1e-9:
                p, v = self.p[self.index[name]], self.v[self.index[name]]
            else:
                P, V = self._predict(name, k, np.array([t_r]))
                p, v = P[0], V[0]
            states[name] = DroneState(_vec3(tuple(p)), _vec3(tuple(v)))
        done = self.done_tasks()
        happened: list[Happening] = [LostDrone(n) for n in lost]
        for name, (_, until, _) in sorted(self.hold.items()):
            if name in states and until > t_r + 1e-9:
                happened.append(DelayedDrone(name, until - t_r))
        known = {o.name for o in self.plan.scene.obstacles}
        happened += [o for o, _ in self.obstacles if o.name not in known]
        happened += [
            p
            for p, _ in self.pylons
            if p.name not in self.plan.scene.task_names and p.name not in done
        ]
        plan_done = tuple(d for d in done if d in self.plan.scene.task_names)
        event = Event(t_r, states, plan_done, tuple(happened))
        began = time.perf_counter()
        try:
            result = replan(self.plan, event, self.scenario.replan, source=f"replan at t = {t:g} s")
        except StlMissionError as exc:
            wall = time.perf_counter() - began
            self.replans.append(
                ReplanRecord(t, t_r, reason, rho, None, False, done, lost, {}, str(exc), None, wall)
            )
            if self.progress:
                self.progress(f"  replan failed: {exc}")
            return
        wall = time.perf_counter() - began
        self.impossible.update(result.impossible)
        # This replan knew about every delay so far: they need no trigger of their own.
        self.delay_triggered |= {h.drone for h in happened if isinstance(h, DelayedDrone)}
        self.pending = (t_r, result.plan)
        self.last_replan_s = t
        self.replans.append(
            ReplanRecord(
                t,
                t_r,
                reason,
                rho,
                result.plan.robustness,
                result.satisfied,
                done,
                lost,
                dict(result.impossible),
                None,
                result.plan,
                wall,
            )
        )
        if self.progress:
            self.progress(f"  replanned from t = {t_r:g} s in {wall:.2f} s: {result.summary()}")

    # ------------------------------------------------------------------- events
    def fire(self, k: int, event: ScriptedEvent) -> None:
        t = k * self.h
        self.fired.append(event)
        what = event.what
        if self.progress:
            self.progress(f"t = {t:g} s: event {what.to_dict()}")
        if isinstance(what, LostDrone):
            self.lost_at[what.drone] = t
            self.trigger(k, "lost", what.drone, f"{what.drone} lost", None)
        elif isinstance(what, DelayedDrone):
            if what.drone not in self.lost_at:
                i = self.index[what.drone]
                self.hold[what.drone] = (t, t + what.duration_s, self.p[i].copy())
                self.delay_triggered.discard(what.drone)
        elif isinstance(what, NewObstacle | ObstacleOnPath):
            if isinstance(what, ObstacleOnPath):
                if what.drone not in self.ref:
                    return
                centre = self._reference(what.drone, round(what.at_time_s / self.h))[0]
                h = what.half_size_m
                what = NewObstacle(what.name, _vec3(tuple(centre - h)), _vec3(tuple(centre + h)))
                self.fired[-1] = ScriptedEvent(event.time_s, what)
            self.obstacles.append((what, t))
            self._monitor_cache = None
            self.force_monitor = True
        elif isinstance(what, NewPylon):
            self.pylons.append((what, t))
            self._monitor_cache = None
            self.trigger(k, "task_added", None, f"task {what.name} added", None)
        else:
            self.gusts.append((what, t))

    def wind(self, t: float) -> tuple[FloatArray, FloatArray]:
        mean = np.asarray(self.scenario.wind.mean_mps2, dtype=float)
        std = np.asarray(self.scenario.wind.gust_std_mps2, dtype=float)
        for gust, start in self.gusts:
            if start - 1e-9 <= t < start + gust.duration_s - 1e-9:
                mean, std = np.asarray(gust.mean_mps2), np.asarray(gust.std_mps2)
        return mean, std

    # --------------------------------------------------------------------- loop
    def run(self) -> None:
        events = list(self.scenario.events)
        tracking = self.scenario.tracking
        phi = math.exp(-self.h / self.scenario.wind.correlation_time_s)
        spread = math.sqrt(1.0 - phi * phi)
        for k in range(self.k_start, self.K + 1):
            t = k * self.h
            if self.pending is not None and t >= self.pending[0] - 1e-9:
                self._install(self.pending[1])
                self.pending = None
            if (k - self.k_start) % self.m == 0:
                self.samples_p.append(self.p.copy())
                self.samples_v.append(self.v.copy())
            while events and events[0].time_s <= t + 1e-9:
                self.fire(k, events.pop(0))
            if k == self.K:
                break
            for name, (start, until, _) in sorted(self.hold.items()):
                if (
                    name not in self.delay_triggered
                    and name not in self.lost_at
                    and until > t
                    and t - start >= self.scenario.triggers.delay_s - 1e-9
                ):
                    self.delay_triggered.add(name)
                    self.trigger(k, "delay", name, f"{name} held for {t - start:g} s", None)
            on_grid = (k - self.k_start) % self.m == 0
            if (
                on_grid
                and self.pending is None
                and (self.force_monitor or (k - self.k_start) % self.monitor_every == 0)
            ):
                self.force_monitor = False
                rho = self.predicted_robustness(k)
                recent = t - self.last_replan_s < self.scenario.triggers.min_interval_s - 1e-9
                if rho >= self.threshold:
                    self.monitor_armed = True
                elif self.monitor_armed and not recent:
                    self.monitor_armed = False
                    self.trigger(
                        k,
                        "robustness",
                        None,
                        f"predicted robustness {rho:.4g} below {self.threshold:g}",
                        rho,
                    )
            mean, std = self.wind(t)
            xi = self.rng.standard_normal((len(self.names), 3))
            for i, name in enumerate(self.names):
                if name in self.lost_at:
                    continue
                held = self.hold.get(name)
                if held is not None and held[0] - 1e-9 <= t < held[1] - 1e-9:
                    pr, vr, ar = held[2], np.zeros(3), np.zeros(3)
                else:
                    pr, vr, ar = self._reference(name, k)
                u = ar + tracking.kp * (pr - self.p[i]) + tracking.kd * (vr - self.v[i])
                acc = np.clip(u, -self.amax[i], self.amax[i]) + mean + self.gust[i]
                self.p[i] = self.p[i] + self.h * self.v[i] + 0.5 * self.h**2 * acc
                self.v[i] = self.v[i] + self.h * acc
            self.gust = phi * self.gust + spread * std[None, :] * xi

    # ------------------------------------------------------------------ final
    def final(self) -> tuple[float, tuple[tuple[str, float], ...]]:
        from stlmission.spec import build_spec
        from stlmission.stl import Always, And, Interval, robustness

        scene = self.plan0.scene
        spec = build_spec(scene, self.t_start)
        ends = {n: self.lost_at.get(n, self.mission.horizon_s) for n in self.names}
        clauses: list[tuple[str, Formula]] = []
        for c in spec.clauses:
            if c.kind in ("pylon", "scan") and c.name in self.impossible:
                continue
            drones = _drones_of(c.formula)
            lost = [d for d in drones if d in self.lost_at]
            if c.kind == "home" and lost:
                continue
            if c.kind in ("workspace", "obstacles", "separation") and lost:
                assert isinstance(c.formula, Always)
                end = min(ends[d] for d in drones) - self.t_start
                if end < 0:
                    continue
                clauses.append((c.name, Always(Interval(0.0, end), c.formula.child)))
                continue
            clauses.append((c.name, c.formula))
        clauses += _new_region_clauses(
            scene,
            self.obstacles,
            [(p, t) for p, t in self.pylons if p.name not in self.impossible],
            self.t_start,
            ends,
            self.names,
            self.impossible,
        )
        env = _environment(scene, self.obstacles, self.pylons)
        P, V = self._flown()
        trace = self._trace(P, V, self.t_start, self.names)
        values = tuple((n, float(robustness(f, trace, env))) for n, f in clauses)
        total = float(robustness(And(tuple(f for _, f in clauses)), trace, env))
        return total, values


def _drones_of(formula: Formula) -> tuple[str, ...]:
    names: list[str] = []
    for node in formula.subformulas():
        of = getattr(node, "drones", None)
        if callable(of):
            names += [n for n in of() if n not in names]
    return tuple(names)


def _pylon_visit(p: NewPylon, drones: list[str]) -> Formula:
    from stlmission.stl import Always, InBox, Interval, Or

    visits = tuple(Always(Interval(0.0, p.dwell_s), InBox(d, p.name)) for d in drones)
    return visits[0] if len(visits) == 1 else Or(visits)


def _new_region_clauses(
    scene: Scene,
    obstacles: list[tuple[NewObstacle, float]],
    pylons: list[tuple[NewPylon, float]],
    t0: float,
    ends: dict[str, float],
    drones: list[str],
    impossible: dict[str, str],
) -> list[tuple[str, Formula]]:
    """Clauses for obstacles and tasks that appeared at known times (module docs)."""
    from stlmission.stl import Always, Eventually, Interval, OutBox

    horizon = scene.mission.horizon_s
    out: list[tuple[str, Formula]] = []
    for o, appeared in obstacles:
        for d in drones:
            lo, hi = max(appeared, t0) - t0, ends[d] - t0
            if hi >= lo:
                out.append(
                    (f"new_obstacle_{o.name}_{d}", Always(Interval(lo, hi), OutBox(d, o.name)))
                )
    for p, added in pylons:
        if p.name in impossible:
            continue
        lo, hi = max(added, t0) - t0, horizon - p.dwell_s - t0
        if hi >= lo:
            out.append((p.name, Eventually(Interval(lo, hi), _pylon_visit(p, drones))))
    return out


def _environment(
    scene: Scene, obstacles: list[tuple[NewObstacle, float]], pylons: list[tuple[NewPylon, float]]
) -> Environment:
    from stlmission.spec import build_environment
    from stlmission.stl import Box, Environment

    env = build_environment(scene)
    boxes = dict(env.boxes)
    for o, _ in obstacles:
        boxes[o.name] = Box(o.lo, o.hi)
    for p, _ in pylons:
        boxes[p.name] = Box(p.lo(), p.hi())
    return Environment(boxes=boxes, segments=dict(env.segments), paths=dict(env.paths))


def simulate(
    plan: Plan,
    scenario: Scenario,
    *,
    seed: int | None = None,
    replanning: bool = True,
    progress: Progress | None = None,
    source: str = "<scenario>",
) -> SimulationResult:
    """Fly ``plan`` through ``scenario`` (see the module docs).

    Parameters
    ----------
    plan
        The plan to execute (a replanned plan starts at its own start time).
    scenario
        Disturbances, scripted events and trigger settings.
    seed
        Seed of the gusts' random generator (default: the scenario's).
    replanning
        ``False`` records triggers but never replans (the baseline to compare with).

    Raises
    ------
    ScenarioError
        The scenario does not fit the plan.
    """
    began = time.perf_counter()
    step = check_scenario(plan, scenario, source)
    seed = scenario.seed if seed is None else seed
    sim = _Simulation(plan, scenario, seed, replanning, step, progress)
    sim.run()
    total, clauses = sim.final()
    P, V = sim._flown()
    times: FloatArray = sim.t_start + sim.dt * np.arange(P.shape[0], dtype=float)
    timings = {"total_s": time.perf_counter() - began}
    for i, r in enumerate(sim.replans, start=1):
        timings[f"replan_{i}_s"] = r.wall_s
    return SimulationResult(
        mission=plan.scene.mission.name,
        scenario=scenario,
        seed=seed,
        replanning=replanning,
        step_s=step,
        sample_period_s=sim.dt,
        times=times,
        positions={n: P[:, i] for i, n in enumerate(sim.names)},
        velocities={n: V[:, i] for i, n in enumerate(sim.names)},
        lost_at=dict(sim.lost_at),
        events=tuple(sim.fired),
        triggers=tuple(sim.triggers),
        replans=tuple(sim.replans),
        final_robustness=total,
        final_clauses=clauses,
        excluded_tasks=tuple(sorted(sim.impossible)),
        timings=timings,
    )


def simulate_stage(
    plan_doc: Any,
    plan: Plan,
    scenario: Scenario,
    *,
    seed: int | None = None,
    replanning: bool = True,
    progress: Progress | None = None,
    source: str = "<scenario>",
) -> tuple[SimulationResult, Any]:
    """Simulate and build the ``simulation`` artefact (``stlmission simulate``)."""
    from stlmission.artefacts import make_provenance
    from stlmission.replan import _artefact, solver_versions

    result = simulate(
        plan, scenario, seed=seed, replanning=replanning, progress=progress, source=source
    )
    provenance = make_provenance(
        "simulate",
        {"plan": plan_doc, "scenario": scenario.to_dict()},
        options={"replanning": replanning},
        solvers={"numpy": np.__version__, **(solver_versions() if result.replans else {})},
        seed=result.seed,
    )
    return result, _artefact("simulation", result.to_dict(), provenance)
