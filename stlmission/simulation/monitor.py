"""The closed loop's monitor: flown traces, predicted robustness, tasks done, final verdict."""

from __future__ import annotations

import dataclasses
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission._types import FloatArray
from stlmission.simulation.formulas import (
    _drones_of,
    _environment,
    _new_region_clauses,
    _pylon_visit,
)
from stlmission.simulation.state import LOST_OFFSET_M, _State

if TYPE_CHECKING:
    from stlmission.spec import MissionSpec
    from stlmission.stl import Environment, Formula


class _Monitored(_State):
    """The monitor: flown traces, the current formula (with the regions added since the
    plan), the predicted robustness ρ̂, the tasks done and the final verdict."""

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

    def _monitor_formula(self) -> tuple[MissionSpec, Formula, Environment]:
        key = (len(self.obstacles), len(self.pylons))
        if self._monitor_cache is not None and self._monitor_cache[:2] == key:
            return self._monitor_cache[2:]
        from stlmission.spec import build_spec

        spec = build_spec(self.plan.scene, self.t_plan, grid=self.grid)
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

        formula = And(tuple(c.formula for c in (*spec.clauses, *extra)))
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
            if c.kind.is_task and isinstance(c.formula, Eventually):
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

    def _predict(self, name: str, k: int, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Predicted positions and velocities at ``times`` (> now): the reference plus
        the free response of the tracking error (module docs); a held drone stays put
        until its delay ends and then starts from rest."""
        from scipy.linalg import expm

        i = self.index[name]
        t_now = k * self.h
        held = self.hold.get(name)
        brake = self.brakes.get(name)
        if brake is not None and (held is None or held[1] <= t_now):
            # Braking starts from the measured state: the reference is what it does.
            P, V, _ = brake.at(times)
            return P, V
        wp = self.plan.drone(name).waypoints
        start_t, p0, v0 = t_now, self.p[i], self.v[i]
        if held is not None and held[1] > t_now:
            start_t, p0, v0 = held[1], held[2], np.zeros(3)
        r0 = wp.evaluate(np.array([start_t]))
        state = np.stack([p0 - r0.p[0], v0 - r0.v[0]])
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
            propagator = self.phi if abs(gap - self.dt) < 1e-9 else np.asarray(expm(A * gap))
            state = propagator @ state
            previous = t
            P[j], V[j] = ref.p[j] + state[0], ref.v[j] + state[1]
        return P, V

    def final(self) -> tuple[float, tuple[tuple[str, float], ...]]:
        from stlmission.spec import Clause, ClauseKind, build_spec
        from stlmission.stl import Always, And, Interval, robustness

        scene = self.plan0.scene
        spec = build_spec(scene, self.t_start, grid=self.grid)
        ends = {n: self.lost_at.get(n, self.mission.horizon_s) for n in self.names}
        clauses: list[Clause] = []
        for c in spec.clauses:
            if c.kind.is_task and c.name in self.impossible:
                continue
            drones = _drones_of(c.formula)
            lost = [d for d in drones if d in self.lost_at]
            if c.kind in (ClauseKind.HOME, ClauseKind.ENDURANCE) and lost:
                continue
            if c.kind.is_safety and lost:
                assert isinstance(c.formula, Always)
                end = min(ends[d] for d in drones) - self.t_start
                if end < 0:
                    continue
                cut = Always(Interval(0.0, end), c.formula.child)
                clauses.append(dataclasses.replace(c, formula=cut))
                continue
            clauses.append(c)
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
        values = tuple((c.name, float(robustness(c.formula, trace, env))) for c in clauses)
        total = float(robustness(And(tuple(c.formula for c in clauses)), trace, env))
        return total, values
