"""The closed loop's monitor: the current formula, predicted robustness ρ̂, tasks done and
the final verdict, read from the loop's state (module docs of :mod:`stlmission.simulation`).

The monitor predicts the future as the plant's own tracking loop would fly it: the
reference plus the free response of the tracking error.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.stl import (
    Always,
    And,
    Environment,
    Eventually,
    Formula,
    Interval,
    Trace,
    horizon_samples,
    robustness,
    robustness_signal,
)
from stlmission.model.labels import ClauseKind
from stlmission.model.plan import Plan
from stlmission.simulation.formulas import (
    drones_of,
    environment_with,
    new_region_clauses,
    pylon_visit,
)
from stlmission.simulation.scenario import Tracking
from stlmission.simulation.state import LoopState
from stlmission.spec import Clause, MissionSpec, build_spec


def _error_propagator(tracking: Tracking, dt: float) -> FloatArray:
    """exp(A dt) of the error dynamics e'' + kd e' + kp e = 0, state (e, e')."""
    from scipy.linalg import expm

    A = np.array([[0.0, 1.0], [-tracking.kp, -tracking.kd]])
    return np.asarray(expm(A * dt), dtype=float)


def trace_of(state: LoopState, P: FloatArray, V: FloatArray, t0: float, names: list[str]) -> Trace:
    """The trace of drones ``names`` in flown samples (n, D, 3) starting at ``t0``."""
    return Trace(
        state.dt,
        {n: P[:, state.index[n]] for n in names},
        {n: V[:, state.index[n]] for n in names},
        t0,
    )


class Monitor:
    """What the flown and predicted trace says of the current plan: ρ̂, tasks done, and
    at the end the verdict on the whole flight. Predicts with the plant's tracking loop."""

    def __init__(self, state: LoopState) -> None:
        self.state = state
        # The error model the monitor predicts with: the plant's own loop.
        self.tracking = state.plant.tracking
        self.phi = _error_propagator(self.tracking, state.dt)
        self._cache: tuple[Plan, int, int, MissionSpec, Formula, Environment] | None = None

    def formula(self) -> tuple[MissionSpec, Formula, Environment]:
        """The current plan's spec, and its formula and environment with the regions
        (obstacles, tasks) that appeared since; recomputed when either changes."""
        s = self.state
        key = (len(s.obstacles), len(s.pylons))
        if self._cache is not None and self._cache[0] is s.plan and self._cache[1:3] == key:
            return self._cache[3:]
        spec = build_spec(s.plan.scene, s.t_plan, grid=s.grid)
        names = [d.name for d in s.plan.drones]
        known = {o.name for o in s.plan.scene.obstacles}
        extra = new_region_clauses(
            s.plan.scene,
            [(o, t) for o, t in s.obstacles if o.name not in known],
            [(p, t) for p, t in s.pylons if p.name not in s.plan.scene.task_names],
            s.t_plan,
            {n: s.mission.horizon_s for n in names},
            names,
            s.impossible,
        )
        formula = And(tuple(c.formula for c in (*spec.clauses, *extra)))
        env = environment_with(s.plan.scene, s.obstacles, s.pylons)
        self._cache = (s.plan, *key, spec, formula, env)
        return spec, formula, env

    def predicted_robustness(self, k: int) -> float:
        """ρ̂ of the current plan at step k (k on the sample grid), see the module docs."""
        s = self.state
        _, formula, env = self.formula()
        P, V = s.flown(far=False)
        i_plan = round((s.t_plan - s.t_start) / s.dt)
        P, V = P[i_plan:], V[i_plan:]
        n_plan = s.plan.drones[0].waypoints.sample(s.dt).t.size
        future = n_plan - P.shape[0]
        names = [d.name for d in s.plan.drones]
        if future > 0:
            t_last = s.t_plan + s.dt * (P.shape[0] - 1)
            times = t_last + s.dt * np.arange(1, future + 1)
            extra_p = np.zeros((future, len(s.names), 3))
            extra_v = np.zeros((future, len(s.names), 3))
            for name in names:
                i = s.index[name]
                if name in s.lost_at:
                    extra_p[:, i] = s.p[i]
                    continue
                extra_p[:, i], extra_v[:, i] = self.predict(name, k, times)
            P = np.concatenate([P, extra_p])
            V = np.concatenate([V, extra_v])
        trace = trace_of(s, P, V, s.t_plan, names)
        return float(robustness(formula, trace, env))

    def done_tasks(self) -> tuple[str, ...]:
        """Tasks of the current plan (or added since) whose clause holds on the flown part."""
        s = self.state
        spec, _, env = self.formula()
        P, V = s.flown()
        i_plan = round((s.t_plan - s.t_start) / s.dt)
        names = [d.name for d in s.plan.drones]
        trace = trace_of(s, P[i_plan:], V[i_plan:], s.t_plan, names)
        formulas: list[tuple[str, Formula]] = []
        for c in spec.clauses:
            if c.kind.is_task and isinstance(c.formula, Eventually):
                formulas.append((c.name, c.formula.child))
        for p, _ in s.pylons:
            if p.name not in s.plan.scene.task_names:
                formulas.append((p.name, pylon_visit(p, names)))
        done = []
        for name, visit in formulas:
            if horizon_samples(visit, s.dt) > trace.n_samples - 1:
                continue
            if float(np.max(robustness_signal(visit, trace, env))) >= 0.0:
                done.append(name)
        return tuple(sorted(done))

    def predict(self, name: str, k: int, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted positions and velocities at ``times`` (> now): the reference plus
        the free response of the tracking error (module docs); a held drone stays put
        until its delay ends and then starts from rest."""
        from scipy.linalg import expm

        s = self.state
        i = s.index[name]
        t_now = k * s.h
        held = s.hold.get(name)
        brake = s.brakes.get(name)
        if brake is not None and (held is None or held[1] <= t_now):
            # Braking starts from the measured state: the reference is what it does.
            P, V, _ = brake.at(times)
            return P, V
        wp = s.plan.drone(name).waypoints
        start_t, p0, v0 = t_now, s.p[i], s.v[i]
        if held is not None and held[1] > t_now:
            start_t, p0, v0 = held[1], held[2], np.zeros(3)
        r0 = wp.evaluate(np.array([start_t]))
        error = np.stack([p0 - r0.p[0], v0 - r0.v[0]])
        ref = wp.evaluate(times)
        A = np.array([[0.0, 1.0], [-self.tracking.kp, -self.tracking.kd]])
        P = np.empty((len(times), 3))
        V = np.empty((len(times), 3))
        previous = start_t
        for j, t in enumerate(times):
            if t <= start_t + 1e-9:
                P[j], V[j] = p0, v0
                continue
            gap = t - previous
            propagator = self.phi if abs(gap - s.dt) < 1e-9 else np.asarray(expm(A * gap))
            error = propagator @ error
            previous = t
            P[j], V[j] = ref.p[j] + error[0], ref.v[j] + error[1]
        return P, V

    def final(self) -> tuple[float, tuple[tuple[str, float], ...]]:
        """The exact robustness of the flown trace, total and per clause (module docs)."""
        s = self.state
        scene = s.plan0.scene
        spec = build_spec(scene, s.t_start, grid=s.grid)
        ends = {n: s.lost_at.get(n, s.mission.horizon_s) for n in s.names}
        clauses: list[Clause] = []
        for c in spec.clauses:
            if c.kind.is_task and c.name in s.impossible:
                continue
            drones = drones_of(c.formula)
            lost = [d for d in drones if d in s.lost_at]
            if c.kind in (ClauseKind.HOME, ClauseKind.ENDURANCE) and lost:
                continue
            if c.kind.is_safety and lost:
                assert isinstance(c.formula, Always)
                end = min(ends[d] for d in drones) - s.t_start
                if end < 0:
                    continue
                cut = Always(Interval(0.0, end), c.formula.child)
                clauses.append(dataclasses.replace(c, formula=cut))
                continue
            clauses.append(c)
        clauses += new_region_clauses(
            scene,
            s.obstacles,
            [(p, t) for p, t in s.pylons if p.name not in s.impossible],
            s.t_start,
            ends,
            s.names,
            s.impossible,
        )
        env = environment_with(scene, s.obstacles, s.pylons)
        P, V = s.flown()
        trace = trace_of(s, P, V, s.t_start, s.names)
        values = tuple((c.name, float(robustness(c.formula, trace, env))) for c in clauses)
        total = float(robustness(And(tuple(c.formula for c in clauses)), trace, env))
        return total, values
