"""The closed loop's replanning: triggers answered by one replan, braking meanwhile."""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Any

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import StlMissionError
from stlmission.maths.braking import BrakeReference, choose_braking
from stlmission.maths.stl import Always, And, Formula, InBox, Interval, Trace, robustness
from stlmission.model.events import (
    DelayedDrone,
    DroneState,
    Event,
    Happening,
    LostDrone,
)
from stlmission.model.scene import BladeScanTask
from stlmission.replan_policy import assured_replan
from stlmission.simulation.monitor import _Monitored
from stlmission.simulation.results import ReplanRecord, TriggerRecord
from stlmission.simulation.scenario import (
    _vec3,
)
from stlmission.spec import build_environment, scan_body, scan_ends


class _Replanning(_Monitored):
    """Answering triggers: one replan per step's triggers, computed during its latency,
    with braking for the drones the current plan would bring too close to a new obstacle."""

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

    def _brake_if_unsafe(self, k: int, t_r: float, names: list[str]) -> dict[str, BrakeReference]:
        """Make the drones for which flying the current plan until ``t_r`` and stopping
        from there comes closer than ζ to an obstacle the plan does not know brake now,
        with the gentlest response that keeps ζ, else the one keeping the most clearance
        (see :mod:`stlmission.maths.braking`); warn, saying so when none keeps ζ."""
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

    def _begun(self, k: int, t_r: float, names: list[str]) -> tuple[str, ...]:
        """The current plan's tasks in progress at ``t_r`` (by a drone of ``names``) whose
        part from their window's start to ``t_r`` satisfies them with robustness at
        least ζ: flown up to now, predicted from now to ``t_r`` (as the replan's start
        state is). A pylon visit: in its box all along; a scan: at its start condition
        when the window began, in its tube and under its speed all along. The replan
        asks such a task only for its rest, certified at ζ too, so the whole task keeps
        ζ; a task flown with less is done again in full."""
        scene = self.plan.scene
        tasks: dict[str, Any] = {p.name: p for p in scene.pylons}
        tasks |= {s.name: s for s in scene.scans}
        P, V = self._flown(far=False)
        env = None
        out = []
        for w in self.plan.windows:
            if w.drone not in names or w.task not in tasks or w.start_s < self.t_start - 1e-9:
                continue
            if not w.start_s < t_r - 1e-6 < w.end_s - 1e-6:
                continue
            i, i0 = self.index[w.drone], round((w.start_s - self.t_start) / self.dt)
            n = round((t_r - w.start_s) / self.dt) + 1
            p, v = P[i0 : i0 + n, i], V[i0 : i0 + n, i]
            if p.shape[0] < n:
                times = w.start_s + self.dt * np.arange(p.shape[0], n, dtype=float)
                p_next, v_next = self._predict(w.drone, k, times)
                p, v = np.concatenate([p, p_next]), np.concatenate([v, v_next])
            task, span = tasks[w.task], Interval(0.0, t_r - w.start_s)
            prefix: Formula
            if isinstance(task, BladeScanTask):
                first, _ = scan_ends(task, w.drone, w.reversed)
                prefix = And((Always(span, scan_body(task, w.drone, self.T)), first))
            else:
                prefix = Always(span, InBox(w.drone, task.name))
            env = env or build_environment(scene)
            trace = self._trace_of(w.drone, p, v, w.start_s)
            if float(robustness(prefix, trace, env)) >= self.mission.robustness_threshold:
                out.append(w.task)
        return tuple(sorted(out))

    def _trace_of(self, name: str, p: FloatArray, v: FloatArray, t0: float) -> Any:

        return Trace(self.dt, {name: p}, {name: v}, t0)

    def _replan(self, k: int, t_r: float, reasons: tuple[str, ...], rho: float | None) -> None:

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
        begun = self._begun(k, t_r, list(states))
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
                begun=begun,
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
