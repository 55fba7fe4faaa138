"""The closed loop's replanner: the triggers of one step answered by one replan, computed
during its latency, with braking meanwhile for the drones the current plan would bring
too close to a new obstacle. The policy (:func:`~stlmission.replanning.policy.assured_replan`)
decides how hard to try; this module decides from which state and what it knows.
"""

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
    vec3,
)
from stlmission.model.scene import BladeScanTask
from stlmission.replanning.policy import assured_replan
from stlmission.simulation.monitor import Monitor
from stlmission.simulation.results import ReplanRecord, TriggerRecord
from stlmission.simulation.state import LoopState
from stlmission.simulation.triggers import Request
from stlmission.spec import build_environment, scan_body, scan_ends


class Replanner:
    """Answers the triggers of a step with one replan (or records them, with replanning
    off): its trigger records, its replans, and the time of the last one adopted."""

    def __init__(self, state: LoopState, monitor: Monitor, replanning: bool) -> None:
        self.state = state
        self.monitor = monitor
        self.replanning = replanning
        trig = state.scenario.triggers
        self.latency = trig.latency_s if trig.latency_s is not None else state.T
        self.triggers: list[TriggerRecord] = []
        self.replans: list[ReplanRecord] = []
        self.last_replan_s = -math.inf

    def answer(self, k: int, requests: list[Request]) -> set[str]:
        """Record the triggers raised at step ``k`` and answer them with one replan;
        return the drones whose delays the replan knew about (they need no trigger).

        A replan is computed during its latency (from now to its start on the segment
        grid); scripted events arriving meanwhile are merged into a new replan that
        restarts now, so every replan's start is its last trigger plus the latency.
        """
        s = self.state
        t = k * s.h
        trig = s.scenario.triggers
        mandatory = any(reason != "robustness" for reason, *_ in requests)
        adopted = len([r for r in self.replans if r.error is None and not r.superseded])
        acted = self.replanning and (s.pending is None or mandatory) and adopted < trig.max_replans
        t_r = s.T * math.ceil((t + self.latency) / s.T - 1e-9)
        late = t_r > s.mission.horizon_s - s.T + 1e-9
        acted = acted and not late
        now = None
        if (
            any(rho is None for *_, rho in requests)
            and s.pending is None
            and (k - s.k_start) % s.m == 0
        ):
            now = self.monitor.predicted_robustness(k)
        for reason, drone, detail, rho in requests:
            detail += "; too late to replan" if late else ""
            rho = now if rho is None else rho
            self.triggers.append(TriggerRecord(t, reason, drone, detail, rho, acted))
            if s.progress:
                tail = "" if acted else ", not acted on"
                s.progress(f"t = {t:g} s: trigger {reason} ({detail}){tail}")
        if not acted:
            return set()
        reasons = tuple(dict.fromkeys(reason for reason, *_ in requests))
        if s.pending is not None:
            s.pending = None
            merged = self.replans[-1]
            self.replans[-1] = dataclasses.replace(merged, superseded=True)
            reasons = tuple(dict.fromkeys(merged.reasons + reasons))
            if s.progress:
                s.progress(f"t = {t:g} s: merged into the replan being computed, restarted")
        first = requests[0][3] if requests[0][3] is not None else now
        return self._replan(k, t_r, reasons, first)

    def _brake_if_unsafe(self, k: int, t_r: float, names: list[str]) -> dict[str, BrakeReference]:
        """Make the drones for which flying the current plan until ``t_r`` and stopping
        from there comes closer than ζ to an obstacle the plan does not know brake now,
        with the gentlest response that keeps ζ, else the one keeping the most clearance
        (see :mod:`stlmission.maths.braking`); warn, saying so when none keeps ζ."""
        s = self.state
        t = k * s.h
        known = {o.name for o in s.plan.scene.obstacles}
        new = [o for o, _ in s.obstacles if o.name not in known]
        if t_r <= t + 1e-9 or not new:
            return {}
        zeta = s.mission.robustness_threshold
        steps = max(1, round((t_r - t) / s.h))
        times: FloatArray = t + s.h * np.arange(1, steps + 1, dtype=float)
        out: dict[str, BrakeReference] = {}
        boxes = [(np.asarray(o.lo), np.asarray(o.hi)) for o in new]
        for name in names:
            i = s.index[name]
            held = s.hold.get(name)
            if name in s.brakes or (held is not None and held[1] > t - 1e-9):
                continue
            P, V = self.monitor.predict(name, k, times)
            response = choose_braking(t, s.p[i], s.v[i], s.amax[i], P, V[-1], boxes, zeta, s.h)
            if response is None:
                continue
            brake, flying, stopping = response
            s.brakes[name] = brake
            out[name] = brake
            honest = (
                ""
                if stopping >= zeta
                else f"; NO braking within its limits keeps {zeta:g} m ({zeta - stopping:.3g} m "
                "short): it will enter the obstacle's margin unless the replan evades"
            )
            s.warn(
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
        s = self.state
        scene = s.plan.scene
        tasks: dict[str, Any] = {p.name: p for p in scene.pylons}
        tasks |= {scan.name: scan for scan in scene.scans}
        P, V = s.flown(far=False)
        env = None
        out = []
        for w in s.plan.windows:
            if w.drone not in names or w.task not in tasks or w.start_s < s.t_start - 1e-9:
                continue
            if not w.start_s < t_r - 1e-6 < w.end_s - 1e-6:
                continue
            i, i0 = s.index[w.drone], round((w.start_s - s.t_start) / s.dt)
            n = round((t_r - w.start_s) / s.dt) + 1
            p, v = P[i0 : i0 + n, i], V[i0 : i0 + n, i]
            if p.shape[0] < n:
                times = w.start_s + s.dt * np.arange(p.shape[0], n, dtype=float)
                p_next, v_next = self.monitor.predict(w.drone, k, times)
                p, v = np.concatenate([p, p_next]), np.concatenate([v, v_next])
            task, span = tasks[w.task], Interval(0.0, t_r - w.start_s)
            prefix: Formula
            if isinstance(task, BladeScanTask):
                first, _ = scan_ends(task, w.drone, w.reversed)
                prefix = And((Always(span, scan_body(task, w.drone, s.T)), first))
            else:
                prefix = Always(span, InBox(w.drone, task.name))
            env = env or build_environment(scene)
            trace = self._trace_of(w.drone, p, v, w.start_s)
            if float(robustness(prefix, trace, env)) >= s.mission.robustness_threshold:
                out.append(w.task)
        return tuple(sorted(out))

    def _trace_of(self, name: str, p: FloatArray, v: FloatArray, t0: float) -> Trace:
        return Trace(self.state.dt, {name: p}, {name: v}, t0)

    def _replan(self, k: int, t_r: float, reasons: tuple[str, ...], rho: float | None) -> set[str]:
        """Replan from the state predicted at ``t_r`` with everything known by now; on
        success the plan is pending until ``t_r``. Returns the drones whose delays the
        replan knew about (none if it failed)."""
        s = self.state
        t = k * s.h
        names = [d.name for d in s.plan.drones]
        lost = tuple(n for n in names if n in s.lost_at)
        braking = self._brake_if_unsafe(k, t_r, [n for n in names if n not in lost])
        states = {}
        for name in names:
            if name in lost:
                continue
            held = s.hold.get(name)
            if held is not None and held[1] > t_r:
                p, v = held[2], np.zeros(3)
            elif t_r <= t + 1e-9:
                p, v = s.p[s.index[name]], s.v[s.index[name]]
            else:
                P, V = self.monitor.predict(name, k, np.array([t_r]))
                p, v = P[0], V[0]
            states[name] = DroneState(vec3(tuple(p)), vec3(tuple(v)))
        done = self.monitor.done_tasks()
        happened: list[Happening] = [LostDrone(n) for n in lost]
        for name, (_, until, _) in sorted(s.hold.items()):
            if name in states and until > t_r + 1e-9:
                happened.append(DelayedDrone(name, until - t_r))
        known = {o.name for o in s.plan.scene.obstacles}
        happened += [o for o, _ in s.obstacles if o.name not in known]
        happened += [
            p for p, _ in s.pylons if p.name not in s.plan.scene.task_names and p.name not in done
        ]
        plan_done = tuple(d for d in done if d in s.plan.scene.task_names)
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
                s.plan,
                event,
                s.scenario.replan,
                progress=s.progress,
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
            s.warn(t, "replan_failed", None, f"t = {t:g} s: replan failed: {exc}")
            return set()
        wall = time.perf_counter() - began
        result = assured.result
        s.impossible.update(result.impossible)
        s.pending = (t_r, result.plan)
        self.last_replan_s = t
        self.replans.append(
            ReplanRecord(
                **record,
                robustness_after=result.plan.robustness,
                satisfied=result.satisfied,
                within_margin=result.within_margin,
                impossible_tasks=dict(result.impossible),
                error=None,
                plan=result.plan,
                wall_s=wall,
                attempts=assured.attempts,
                warning=assured.warning,
            )
        )
        if s.progress:
            s.progress(f"  replanned from t = {t_r:g} s in {wall:.2f} s: {result.summary()}")
        if assured.warning is not None:
            w = assured.warning
            s.warn(t, "below_threshold", w.drone, f"t = {t:g} s: {w.message}")
        # This replan knew about every delay so far: they need no trigger of their own.
        return {h.drone for h in happened if isinstance(h, DelayedDrone)}
