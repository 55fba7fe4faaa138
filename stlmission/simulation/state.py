r"""The closed loop's state: plant, flown samples, events so far, the plan flown and its
reference on the step grid.

The plans' :class:`~stlmission.dynamics.Grid` (segment time :math:`T`, sample period
:math:`\Delta t`) is an argument, read once by :func:`~stlmission.simulation.simulate`.
The step grid is a :class:`~stlmission.dynamics.Grid` too: ``m`` integration steps per
sample, so ``m · per_segment`` per segment; its times come from
:meth:`~stlmission.dynamics.Grid.between`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np

from stlmission._types import FloatArray
from stlmission.braking import BrakeReference
from stlmission.dynamics import Grid
from stlmission.events import (
    NewObstacle,
    NewPylon,
)
from stlmission.simulation.results import ReplanRecord, SimulationWarning, TriggerRecord
from stlmission.simulation.scenario import (
    Gust,
    Scenario,
    ScriptedEvent,
    Tracking,
)

if TYPE_CHECKING:
    from stlmission.plan import Plan
    from stlmission.simulation.plant import Plant, RotorpyOptions
    from stlmission.spec import MissionSpec
    from stlmission.stl import Environment, Formula

Progress = Callable[[str], None]


#: Where a lost drone's samples are put after its loss, beyond the workspace (metres).
LOST_OFFSET_M = 1.0e4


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


class _State:
    """The closed loop's state: the plant, the flown samples, the events so far and the
    plan being flown, with its reference on the step grid.

    ``grid`` is the plans' grid; ``step`` the scenario's integration step, a divisor of
    ``grid.period_s`` (:func:`~stlmission.simulation.scenario.check_scenario`), snapped to
    the period of the step grid ``steps``, ``segment_time_s / (m · per_segment)``.
    """

    def __init__(
        self,
        plan: Plan,
        scenario: Scenario,
        seed: int,
        replanning: bool,
        step: float,
        progress: Progress | None,
        warn: Progress | None = None,
        plant: RotorpyOptions | None = None,
        *,
        grid: Grid,
    ) -> None:
        from stlmission.simulation.plant import PointMassPlant, RotorpyPlant

        self.plan0 = plan
        self.warn = warn
        self.scenario = scenario
        self.replanning = replanning
        self.progress = progress
        mission = plan.scene.mission
        self.mission = mission
        self.grid = grid
        self.T = grid.segment_time_s
        self.dt = grid.period_s
        self.m = round(self.dt / step)
        self.steps = Grid(grid.segment_time_s, grid.per_segment * self.m)
        self.h = step = self.steps.period_s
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
        self.plant: Plant = (
            PointMassPlant(scenario.tracking, self.amax, step)
            if plant is None
            else RotorpyPlant.start(plant, plan, self.p, self.v, step, seed)
        )
        # The error model the monitor predicts with: the plant's own loop.
        self.tracking = self.plant.tracking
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
        # Triggers raised during the current step, answered together by one replan.
        self.requests: list[tuple[str, str | None, str]] = []
        # Drones braking during a replan's latency (until the new plan starts).
        self.brakes: dict[str, BrakeReference] = {}
        self.warnings: list[SimulationWarning] = []
        # (t, ρ̂) at every check of the monitor, for the figures.
        self.monitored: list[tuple[float, float]] = []
        # Robustness triggers fire on a downward crossing of the threshold (or again
        # under a new plan), not at every check while it stays below.
        self.monitor_armed = True
        self.phi = _error_propagator(self.tracking, self.dt)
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
        self.brakes = {}
        self.plan = plan
        self.t_plan = min(d.waypoints.start_time_s for d in plan.drones)
        k_plan = round(self.t_plan / self.h)
        times = self.steps.between(k_plan * self.h, self.K * self.h)
        self.ref = {d.name: _Reference(plan, d.name, times, self.h) for d in plan.drones}
        self.ref_k0 = k_plan
        self._monitor_cache: tuple[int, int, MissionSpec, Formula, Environment] | None = None

    def _reference(self, name: str, k: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        r = self.ref[name]
        i = min(max(k - self.ref_k0, 0), r.p.shape[0] - 1)
        return r.p[i], r.v[i], r.a[i]

    def _warn(self, t: float, kind: str, drone: str | None, message: str) -> None:
        self.warnings.append(SimulationWarning(t, kind, drone, message))
        if self.warn:
            self.warn(message)
