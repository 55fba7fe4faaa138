"""The closed loop: one runner owning the loop's state and the three parts that act on it.

- :class:`~stlmission.simulation.state.LoopState`: plant, flown samples, events so far,
  the plan flown and its reference;
- :class:`~stlmission.simulation.monitor.Monitor`: ρ̂, tasks done, the final verdict;
- :class:`~stlmission.simulation.triggers.Triggers`: when to ask for a replan;
- :class:`~stlmission.simulation.replanning.Replanner`: how a request is answered.

:class:`ClosedLoop` runs the step loop: install a plan that is due, record the sample,
fire the events, hand the triggers' requests to the replanner, advance the plant.
"""

from __future__ import annotations

import math

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.progress import finished, status
from stlmission.maths.dynamics import Grid
from stlmission.model.plan import Plan
from stlmission.simulation.monitor import Monitor
from stlmission.simulation.plant import Guide, RotorpyOptions, brake_flat, hold_flat, plan_flat
from stlmission.simulation.replanning import Replanner
from stlmission.simulation.scenario import Scenario
from stlmission.simulation.state import LoopState, Progress
from stlmission.simulation.triggers import Triggers


class ClosedLoop:
    """A plan flown through a scenario: at every step install a plan that is due, record
    the sample, fire the events and triggers, and advance the drones on the plant."""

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
        self.state = LoopState(plan, scenario, seed, step, progress, warn, plant, grid)
        self.monitor = Monitor(self.state)
        self.triggers = Triggers(self.state, self.monitor)
        self.replanner = Replanner(self.state, self.monitor, replanning)

    def run(self) -> None:
        s = self.state
        events = list(s.scenario.events)
        horizon = s.K * s.h
        for k in range(s.k_start, s.K + 1):
            t = k * s.h
            if s.progress is not None:
                replans = len(self.replanner.replans)
                text = f"simulated {t:.1f} of {horizon:g} s, {replans} replans"
                status(s.progress, "simulate", text, t / horizon)
            if s.pending is not None and t >= s.pending[0] - 1e-9:
                s.install(s.pending[1])
                s.pending = None
                self.triggers.plan_changed()
            if (k - s.k_start) % s.m == 0:
                s.samples_p.append(s.p.copy())
                s.samples_v.append(s.v.copy())
            while events and events[0].time_s <= t + 1e-9:
                self.triggers.fire(k, events.pop(0))
            if k == s.K:
                break
            self.triggers.check_delays(t)
            # Scripted events are answered at once, all of this step's together.
            requests = self.triggers.take_requests()
            if not requests:
                found = self.triggers.robustness(k, self.replanner.last_replan_s)
                requests = [found] if found is not None else []
            if requests:
                self.triggers.delays_answered(self.replanner.answer(k, requests))
            self._advance(k)
        finished(s.progress, "simulate")

    def _advance(self, k: int) -> None:
        """One step of every flying drone on the plant (module docs), then of the gusts."""
        s = self.state
        t = k * s.h
        phi = math.exp(-s.h / s.scenario.wind.correlation_time_s)
        spread = math.sqrt(1.0 - phi * phi)
        mean, std = self.wind(t)
        xi = s.rng.standard_normal((len(s.names), 3))
        guides = {
            i: self._guide(name, k) for i, name in enumerate(s.names) if name not in s.lost_at
        }
        for i in s.plant.advance(t, guides, s.p, s.v, mean, s.gust):
            self._out_of_control(k, s.names[i])
        s.gust = phi * s.gust + spread * std[None, :] * xi

    def _guide(self, name: str, k: int) -> Guide:
        """What ``name`` tracks during step ``k``: a hold, its brake, or its plan."""
        s = self.state
        t = k * s.h
        held = s.hold.get(name)
        brake = s.brakes.get(name)
        if held is not None and held[0] - 1e-9 <= t < held[1] - 1e-9:
            return Guide(held[2], np.zeros(3), np.zeros(3), hold_flat(held[2]))
        if brake is not None:
            P, V, _ = brake.at(np.array([t]))
            a = brake.at(np.array([t + 0.5 * s.h]))[2][0]
            return Guide(P[0], V[0], a, brake_flat(brake))
        pr, vr, ar = s.reference(name, k)
        return Guide(pr, vr, ar, plan_flat(s.plan.drone(name).waypoints))

    def _out_of_control(self, k: int, name: str) -> None:
        """A drone the plant lost control of is lost from now on (and so triggers)."""
        s = self.state
        t = k * s.h
        s.warn(
            t,
            "diverged",
            name,
            f"t = {t:g} s: {name} is out of control (its state is not finite or too far "
            "from its reference): treated as lost",
        )
        s.lost_at[name] = t
        self.triggers.request("lost", name, f"{name} out of control")

    def wind(self, t: float) -> tuple[FloatArray, FloatArray]:
        """The mean wind acceleration and gust deviation at ``t`` (a gust's while it lasts)."""
        s = self.state
        mean = np.asarray(s.scenario.wind.mean_mps2, dtype=float)
        std = np.asarray(s.scenario.wind.gust_std_mps2, dtype=float)
        for gust, start in s.gusts:
            if start - 1e-9 <= t < start + gust.duration_s - 1e-9:
                mean, std = np.asarray(gust.mean_mps2), np.asarray(gust.std_mps2)
        return mean, std
