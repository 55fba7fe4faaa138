r"""The closed loop's state: plant, flown samples, events so far, the plan flown and its
reference on the step grid. The monitor, the triggers and the replanner read it; the
closed-loop runner (:mod:`~stlmission.simulation.closed_loop`) advances it.

The plans' :class:`~stlmission.maths.dynamics.Grid` (segment time :math:`T`, sample period
:math:`\Delta t`) is an argument, read once by :func:`~stlmission.simulation.simulate`.
The step grid is a :class:`~stlmission.maths.dynamics.Grid` too: ``m`` integration steps per
sample, so ``m · per_segment`` per segment; its times come from
:meth:`~stlmission.maths.dynamics.Grid.between`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.braking import BrakeReference
from stlmission.maths.dynamics import Grid
from stlmission.model.events import (
    NewObstacle,
    NewPylon,
)
from stlmission.model.plan import Plan
from stlmission.simulation.plant import Plant, PointMassPlant, RotorpyOptions, RotorpyPlant
from stlmission.simulation.results import SimulationWarning
from stlmission.simulation.scenario import Gust, Scenario, ScriptedEvent

Progress = Callable[[str], None]


#: Where a lost drone's samples are put after its loss, beyond the workspace (metres).
LOST_OFFSET_M = 1.0e4


class _Reference:
    """A plan's reference for one drone, evaluated once on the step grid."""

    def __init__(self, plan: Plan, name: str, times: FloatArray, step: float) -> None:
        wp = plan.drone(name).waypoints
        samples = wp.evaluate(times)
        self.p, self.v = samples.p, samples.v
        # The feed-forward acts over the whole step: taken at its middle, the integrator
        # follows the reference to second order (0.1 mm on the mock-up) instead of first.
        self.a = wp.evaluate(times + 0.5 * step).a


class LoopState:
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
        step: float,
        progress: Progress | None,
        warn: Progress | None,
        plant: RotorpyOptions | None,
        grid: Grid,
    ) -> None:
        self.plan0 = plan
        self.warn_to = warn
        self.scenario = scenario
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
        self.amax = np.asarray([d.limits.acceleration for d in plan.drones])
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
        self.samples_p: list[FloatArray] = []
        self.samples_v: list[FloatArray] = []
        self.lost_at: dict[str, float] = {}
        self.hold: dict[str, tuple[float, float, FloatArray]] = {}
        self.obstacles: list[tuple[NewObstacle, float]] = []
        self.pylons: list[tuple[NewPylon, float]] = []
        self.gusts: list[tuple[Gust, float]] = []
        self.impossible: dict[str, str] = {}
        self.fired: list[ScriptedEvent] = []
        # The replan being computed: (its start time, its plan), installed when due.
        self.pending: tuple[float, Plan] | None = None
        # Drones braking during a replan's latency (until the new plan starts).
        self.brakes: dict[str, BrakeReference] = {}
        self.warnings: list[SimulationWarning] = []
        self.install(plan)

    def install(self, plan: Plan) -> None:
        """Fly ``plan`` from its start on: its reference on the step grid, no brakes."""
        self.brakes = {}
        self.plan = plan
        self.t_plan = min(d.waypoints.start_time_s for d in plan.drones)
        k_plan = round(self.t_plan / self.h)
        times = self.steps.between(k_plan * self.h, self.K * self.h)
        self.ref = {d.name: _Reference(plan, d.name, times, self.h) for d in plan.drones}
        self.ref_k0 = k_plan

    def reference(self, name: str, k: int) -> tuple[FloatArray, FloatArray, FloatArray]:
        """The current plan's (p, v, a) for ``name`` at step ``k`` (clamped to its span)."""
        r = self.ref[name]
        i = min(max(k - self.ref_k0, 0), r.p.shape[0] - 1)
        return r.p[i], r.v[i], r.a[i]

    def warn(self, t: float, kind: str, drone: str | None, message: str) -> None:
        """Keep a warning for the result and pass it on at once."""
        self.warnings.append(SimulationWarning(t, kind, drone, message))
        if self.warn_to:
            self.warn_to(message)

    def flown(self, upto: int | None = None, far: bool = True) -> tuple[FloatArray, FloatArray]:
        """Flown samples (n, D, 3) from the first plan's start; with ``far``, a lost drone's
        samples after its loss are put beyond the workspace (:data:`LOST_OFFSET_M`)."""
        P = np.array(self.samples_p[:upto])
        V = np.array(self.samples_v[:upto])
        if far:
            times = self.t_start + self.dt * np.arange(P.shape[0])
            for name, t_lost in self.lost_at.items():
                after = times > t_lost + 1e-9
                P[after, self.index[name]] = np.asarray(self.mission.workspace.hi) + LOST_OFFSET_M
                V[after, self.index[name]] = 0.0
        return P, V
