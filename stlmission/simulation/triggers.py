"""The closed loop's triggers: scripted events, delays and the robustness monitor."""

from __future__ import annotations

from typing import TYPE_CHECKING

from stlmission.braking import box_clearance
from stlmission.events import (
    DelayedDrone,
    LostDrone,
    NewObstacle,
    NewPylon,
)
from stlmission.simulation.replanning import _Replanning
from stlmission.simulation.scenario import (
    ObstacleOnPath,
    ScriptedEvent,
    _vec3,
)

if TYPE_CHECKING:
    pass


class _Triggered(_Replanning):
    """The triggers: scripted events, delays held too long, and the robustness monitor."""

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

    def _delay_triggers(self, t: float) -> None:
        """Request a replan for each drone held for ``delay_s`` or more (once per hold)."""
        for name, (start, until, _) in sorted(self.hold.items()):
            if (
                name not in self.delay_triggered
                and name not in self.lost_at
                and until > t
                and t - start >= self.scenario.triggers.delay_s - 1e-9
            ):
                self.delay_triggered.add(name)
                self.requests.append(("delay", name, f"{name} held for {t - start:g} s"))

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
        self.monitored.append((t, rho))
        recent = t - self.last_replan_s < self.scenario.triggers.min_interval_s - 1e-9
        if rho >= self.threshold:
            self.monitor_armed = True
        elif self.monitor_armed and not recent:
            self.monitor_armed = False
            detail = f"predicted robustness {rho:.4g} below {self.threshold:g}"
            self.answer(k, [("robustness", None, detail, rho)])
