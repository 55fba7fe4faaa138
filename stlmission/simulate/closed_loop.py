"""The closed-loop simulation: tracking, monitoring, triggers and replans."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from stlmission._types import FloatArray
from stlmission.braking import BrakeReference, box_clearance, choose_braking
from stlmission.events import (
    DelayedDrone,
    DroneState,
    Event,
    Happening,
    LostDrone,
    NewObstacle,
    NewPylon,
)
from stlmission.simulate.formulas import _drones_of, _environment, _new_region_clauses, _pylon_visit
from stlmission.simulate.results import ReplanRecord, SimulationWarning, TriggerRecord
from stlmission.simulate.scenario import (
    Gust,
    ObstacleOnPath,
    Scenario,
    ScriptedEvent,
    Tracking,
    _vec3,
)

if TYPE_CHECKING:
    from stlmission.plan import Plan
    from stlmission.simulate.plant import Guide, Plant, RotorpyOptions
    from stlmission.spec import MissionSpec
    from stlmission.stl import Environment, Formula

Progress = Callable[[str], None]

#: Where a lost drone's samples are put after its loss, beyond the workspace (metres).
LOST_OFFSET_M = 1.0e4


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
        warn: Progress | None = None,
        plant: RotorpyOptions | None = None,
    ) -> None:
        from stlmission.simulate.plant import PointMassPlant, RotorpyPlant

        self.plan0 = plan
        self.warn = warn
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

    # ------------------------------------------------------------------ replans
    def answer(self, k: int, requests: list[tuple[str, str | None, str, float | None]]) -> None:
        """Record the triggers raised at step ``k`` and answer them with one replan.

        A replan is computed during its latency (from now to its start on the segment
        grid); scripted events arriving meanwhile are merged into a new replan that
        restarts now, so every replan's start is its last trigger plus the latency.
        """
        t = k * self.h
        trig = self.scenario.triggers
        mandatory = any(reason != "robustness" for reason, *_ in requests)
        adopted = len([r for r in self.replans if r.error is None and not r.superseded])
        acted = (
            self.replanning and (self.pending is None or mandatory) and adopted < trig.max_replans
        )
        t_r = self.T * math.ceil((t + self.latency) / self.T - 1e-9)
        late = t_r > self.mission.horizon_s - self.T + 1e-9
        acted = acted and not late
        now = None
        if (
            any(rho is None for *_, rho in requests)
            and self.pending is None
            and (k - self.k_start) % self.m == 0
        ):
            now = self.predicted_robustness(k)
        for reason, drone, detail, rho in requests:
            detail += "; too late to replan" if late else ""
            rho = now if rho is None else rho
            self.triggers.append(TriggerRecord(t, reason, drone, detail, rho, acted))
            if self.progress:
                tail = "" if acted else ", not acted on"
                self.progress(f"t = {t:g} s: trigger {reason} ({detail}){tail}")
        if not acted:
            return
        reasons = tuple(dict.fromkeys(reason for reason, *_ in requests))
        if self.pending is not None:
            self.pending = None
            merged = self.replans[-1]
            self.replans[-1] = dataclasses.replace(merged, superseded=True)
            reasons = tuple(dict.fromkeys(merged.reasons + reasons))
            if self.progress:
                self.progress(f"t = {t:g} s: merged into the replan being computed, restarted")
        first = requests[0][3] if requests[0][3] is not None else now
        self._replan(k, t_r, reasons, first)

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

    def _warn(self, t: float, kind: str, drone: str | None, message: str) -> None:
        self.warnings.append(SimulationWarning(t, kind, drone, message))
        if self.warn:
            self.warn(message)

    def _brake_if_unsafe(self, k: int, t_r: float, names: list[str]) -> dict[str, BrakeReference]:
        """Make the drones for which flying the current plan until ``t_r`` and stopping
        from there comes closer than ζ to an obstacle the plan does not know brake now,
        with the gentlest response that keeps ζ, else the one keeping the most clearance
        (see :mod:`stlmission.braking`); warn, saying so when none keeps ζ."""
        t = k * self.h
        known = {o.name for o in self.plan.scene.obstacles}
        new = [o for o, _ in self.obstacles if o.name not in known]
        if t_r <= t + 1e-9 or not new:
            return {}
        zeta = self.mission.robustness_threshold
        steps = max(1, round((t_r - t) / self.h))
        times: FloatArray = t + self.h * np.arange(1, steps + 1, dtype=float)
        out: dict[str, BrakeReference] = {}
        boxes = [(np.asarray(o.lo), np.asarray(o.hi)) for o in new]
        for name in names:
            i = self.index[name]
            held = self.hold.get(name)
            if name in self.brakes or (held is not None and held[1] > t - 1e-9):
                continue
            P, V = self._predict(name, k, times)
            response = choose_braking(
                t, self.p[i], self.v[i], self.amax[i], P, V[-1], boxes, zeta, self.h
            )
            if response is None:
                continue
            brake, flying, stopping = response
            self.brakes[name] = brake
            out[name] = brake
            honest = (
                ""
                if stopping >= zeta
                else f"; NO braking within its limits keeps {zeta:g} m ({zeta - stopping:.3g} m "
                "short): it will enter the obstacle's margin unless the replan evades"
            )
            self._warn(
                t,
                "braking",
                name,
                f"t = {t:g} s: {name} brakes {brake.description} (at rest at t = "
                f"{t + brake.stop_s:.3g} s): flying its plan until the replan starts at "
                f"t = {t_r:g} s and stopping there would bring it within {flying:.3g} m of "
                f"the new obstacle (threshold {zeta:g} m); braking keeps {stopping:.3g} m" + honest,
            )
        return out

    def _replan(self, k: int, t_r: float, reasons: tuple[str, ...], rho: float | None) -> None:
        from stlmission.errors import StlMissionError
        from stlmission.replan_policy import assured_replan

        t = k * self.h
        names = [d.name for d in self.plan.drones]
        lost = tuple(n for n in names if n in self.lost_at)
        braking = self._brake_if_unsafe(k, t_r, [n for n in names if n not in lost])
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
        record: dict[str, Any] = {
            "trigger_time_s": t,
            "start_time_s": t_r,
            "reason": reasons[0],
            "reasons": reasons,
            "robustness_before": rho,
            "done_tasks": done,
            "lost_drones": lost,
            "braking": braking,
        }
        began = time.perf_counter()
        try:
            assured = assured_replan(
                self.plan,
                event,
                self.scenario.replan,
                progress=self.progress,
                source=f"replan at t = {t:g} s",
            )
        except StlMissionError as exc:
            wall = time.perf_counter() - began
            self.replans.append(
                ReplanRecord(
                    **record,
                    robustness_after=None,
                    satisfied=False,
                    impossible_tasks={},
                    error=str(exc),
                    plan=None,
                    wall_s=wall,
                )
            )
            self._warn(t, "replan_failed", None, f"t = {t:g} s: replan failed: {exc}")
            return
        wall = time.perf_counter() - began
        result = assured.result
        self.impossible.update(result.impossible)
        # This replan knew about every delay so far: they need no trigger of their own.
        self.delay_triggered |= {h.drone for h in happened if isinstance(h, DelayedDrone)}
        self.pending = (t_r, result.plan)
        self.last_replan_s = t
        self.replans.append(
            ReplanRecord(
                **record,
                robustness_after=result.plan.robustness,
                satisfied=result.satisfied,
                impossible_tasks=dict(result.impossible),
                error=None,
                plan=result.plan,
                wall_s=wall,
                attempts=assured.attempts,
                warning=assured.warning,
            )
        )
        if self.progress:
            self.progress(f"  replanned from t = {t_r:g} s in {wall:.2f} s: {result.summary()}")
        if assured.warning is not None:
            w = assured.warning
            self._warn(t, "below_threshold", w.drone, f"t = {t:g} s: {w.message}")

    # ------------------------------------------------------------------- events
    def fire(self, k: int, event: ScriptedEvent) -> None:
        """Apply a scripted event; lost drones, obstacles and tasks request a replan."""
        t = k * self.h
        self.fired.append(event)
        what = event.what
        if self.progress:
            self.progress(f"t = {t:g} s: event {what.to_dict()}")
        if isinstance(what, LostDrone):
            self.lost_at[what.drone] = t
            self.requests.append(("lost", what.drone, f"{what.drone} lost"))
        elif isinstance(what, DelayedDrone):
            if what.drone not in self.lost_at:
                i = self.index[what.drone]
                self.hold[what.drone] = (t, t + what.duration_s, self.p[i].copy())
                self.delay_triggered.discard(what.drone)
        elif isinstance(what, NewObstacle | ObstacleOnPath):
            if isinstance(what, ObstacleOnPath):
                if what.drone not in self.ref:
                    return
                what = self._on_path(k, what)
                self.fired[-1] = ScriptedEvent(event.time_s, what)
            self.obstacles.append((what, t))
            self._monitor_cache = None
            self.requests.append(("obstacle", None, f"obstacle {what.name} appeared"))
        elif isinstance(what, NewPylon):
            self.pylons.append((what, t))
            self._monitor_cache = None
            self.requests.append(("task_added", None, f"task {what.name} added"))
        else:
            self.gusts.append((what, t))

    def _on_path(self, k: int, where: ObstacleOnPath) -> NewObstacle:
        """The box centred on the drone's current reference at ``at_time_s``, or, if that
        would put it on the drone (closer than ζ to where it is now, as when it hovers
        for a task), at the first later reference point that is not: a box ahead."""
        i, h = self.index[where.drone], where.half_size_m
        zeta = self.mission.robustness_threshold
        k_at = round(where.at_time_s / self.h)
        centre = self._reference(where.drone, k_at)[0]
        for k_on in range(k_at, self.K + 1):
            c = self._reference(where.drone, k_on)[0]
            if box_clearance(self.p[i], c - h, c + h) >= zeta:
                centre = c
                if k_on > k_at and self.progress:
                    self.progress(
                        f"t = {k * self.h:g} s: {where.name} moved to {where.drone}'s path at "
                        f"{k_on * self.h:g} s (at {where.at_time_s:g} s it would be on it)"
                    )
                break
        return NewObstacle(where.name, _vec3(tuple(centre - h)), _vec3(tuple(centre + h)))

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
                    self.requests.append(("delay", name, f"{name} held for {t - start:g} s"))
            if self.requests:
                # Scripted events are answered at once, all of this step's together.
                requests, self.requests = self.requests, []
                self.answer(k, [(r, d, x, None) for r, d, x in requests])
            else:
                self._monitor(k)
            self._advance(k)

    def _monitor(self, k: int) -> None:
        """The robustness trigger: at most once every ``min_interval_s``."""
        t = k * self.h
        if (
            (k - self.k_start) % self.m != 0
            or self.pending is not None
            or (k - self.k_start) % self.monitor_every != 0
        ):
            return
        rho = self.predicted_robustness(k)
        recent = t - self.last_replan_s < self.scenario.triggers.min_interval_s - 1e-9
        if rho >= self.threshold:
            self.monitor_armed = True
        elif self.monitor_armed and not recent:
            self.monitor_armed = False
            detail = f"predicted robustness {rho:.4g} below {self.threshold:g}"
            self.answer(k, [("robustness", None, detail, rho)])

    def _advance(self, k: int) -> None:
        """One step of every flying drone on the plant (module docs), then of the gusts."""
        t = k * self.h
        phi = math.exp(-self.h / self.scenario.wind.correlation_time_s)
        spread = math.sqrt(1.0 - phi * phi)
        mean, std = self.wind(t)
        xi = self.rng.standard_normal((len(self.names), 3))
        guides = {
            i: self._guide(name, k) for i, name in enumerate(self.names) if name not in self.lost_at
        }
        for i in self.plant.advance(t, guides, self.p, self.v, mean, self.gust):
            self._out_of_control(k, self.names[i])
        self.gust = phi * self.gust + spread * std[None, :] * xi

    def _guide(self, name: str, k: int) -> Guide:
        """What ``name`` tracks during step ``k``: a hold, its brake, or its plan."""
        from stlmission.simulate.plant import Guide, brake_flat, hold_flat, plan_flat

        t = k * self.h
        held = self.hold.get(name)
        brake = self.brakes.get(name)
        if held is not None and held[0] - 1e-9 <= t < held[1] - 1e-9:
            return Guide(held[2], np.zeros(3), np.zeros(3), hold_flat(held[2]))
        if brake is not None:
            P, V, _ = brake.at(np.array([t]))
            a = brake.at(np.array([t + 0.5 * self.h]))[2][0]
            return Guide(P[0], V[0], a, brake_flat(brake))
        pr, vr, ar = self._reference(name, k)
        return Guide(pr, vr, ar, plan_flat(self.plan.drone(name).waypoints))

    def _out_of_control(self, k: int, name: str) -> None:
        """A drone the plant lost control of is lost from now on (and so triggers)."""
        t = k * self.h
        self._warn(
            t,
            "diverged",
            name,
            f"t = {t:g} s: {name} is out of control (its state is not finite or too far "
            "from its reference): treated as lost",
        )
        self.lost_at[name] = t
        self.requests.append(("lost", name, f"{name} out of control"))

    # ------------------------------------------------------------------ final
    def final(self) -> tuple[float, tuple[tuple[str, float], ...]]:
        from stlmission.spec import Clause, ClauseKind, build_spec
        from stlmission.stl import Always, And, Interval, robustness

        scene = self.plan0.scene
        spec = build_spec(scene, self.t_start)
        ends = {n: self.lost_at.get(n, self.mission.horizon_s) for n in self.names}
        clauses: list[Clause] = []
        for c in spec.clauses:
            if c.kind.is_task and c.name in self.impossible:
                continue
            drones = _drones_of(c.formula)
            lost = [d for d in drones if d in self.lost_at]
            if c.kind is ClauseKind.HOME and lost:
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
