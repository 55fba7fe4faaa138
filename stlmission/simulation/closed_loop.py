"""The closed-loop simulation: tracking, monitoring, triggers and replans.

Split along its concerns: :mod:`~stlmission.simulation.state` (plant, samples, plan
reference), :mod:`~stlmission.simulation.monitor` (traces, ρ̂, tasks done, final verdict),
:mod:`~stlmission.simulation.replanning` (one replan per step's triggers, braking),
:mod:`~stlmission.simulation.triggers` (events, delays, robustness monitor) and this
module (the step loop and integration on the plant).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from stlmission._types import FloatArray
from stlmission.progress import finished, status
from stlmission.simulation.triggers import _Triggered

if TYPE_CHECKING:
    from stlmission.simulation.plant import Guide


class _Simulation(_Triggered):
    """The closed loop: at every step install a plan that is due, record the sample, fire
    the events and triggers, and advance the drones on the plant."""

    def run(self) -> None:
        events = list(self.scenario.events)
        horizon = self.K * self.h
        for k in range(self.k_start, self.K + 1):
            t = k * self.h
            if self.progress is not None:
                replans = len(self.replans)
                text = f"simulated {t:.1f} of {horizon:g} s, {replans} replans"
                status(self.progress, "simulate", text, t / horizon)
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
            self._delay_triggers(t)
            if self.requests:
                # Scripted events are answered at once, all of this step's together.
                requests, self.requests = self.requests, []
                self.answer(k, [(r, d, x, None) for r, d, x in requests])
            else:
                self._monitor(k)
            self._advance(k)
        finished(self.progress, "simulate")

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
        from stlmission.simulation.plant import Guide, brake_flat, hold_flat, plan_flat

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

    def wind(self, t: float) -> tuple[FloatArray, FloatArray]:
        mean = np.asarray(self.scenario.wind.mean_mps2, dtype=float)
        std = np.asarray(self.scenario.wind.gust_std_mps2, dtype=float)
        for gust, start in self.gusts:
            if start - 1e-9 <= t < start + gust.duration_s - 1e-9:
                mean, std = np.asarray(gust.mean_mps2), np.asarray(gust.std_mps2)
        return mean, std
