"""The closed loop's triggers: scripted events, delays held too long, and the robustness
monitor. They change the loop's state (a drone lost or held, a region added) and raise
replan requests; the replanner answers them (:mod:`~stlmission.simulation.replanning`).
"""

from __future__ import annotations

from stlmission.maths.braking import box_clearance
from stlmission.model.events import DelayedDrone, LostDrone, NewObstacle, NewPylon, vec3
from stlmission.simulation.monitor import Monitor
from stlmission.simulation.scenario import ObstacleOnPath, ScriptedEvent
from stlmission.simulation.state import LoopState

#: A replan request: (reason, drone or None, what happened, robustness or None).
Request = tuple[str, str | None, str, float | None]


class Triggers:
    """Decides when to ask for a replan: at once for a scripted event, a delay held too
    long or a drone out of control; when ρ̂ crosses the threshold downwards (again only
    under a new plan or after it rose back), at most once every ``min_interval_s``."""

    def __init__(self, state: LoopState, monitor: Monitor) -> None:
        self.state = state
        self.monitor = monitor
        trig = state.scenario.triggers
        self.threshold = (
            trig.robustness_below_m
            if trig.robustness_below_m is not None
            else state.mission.robustness_threshold
        )
        period = trig.monitor_period_s if trig.monitor_period_s is not None else 2 * state.T
        self.monitor_every = max(1, round(period / state.dt)) * state.m
        # Requests raised during the current step, answered together by one replan.
        self.requests: list[Request] = []
        self.delay_triggered: set[str] = set()
        # Robustness triggers fire on a downward crossing of the threshold (or again
        # under a new plan), not at every check while it stays below.
        self.armed = True
        # (t, ρ̂) at every check of the monitor, for the figures.
        self.monitored: list[tuple[float, float]] = []

    def request(self, reason: str, drone: str | None, detail: str) -> None:
        """Ask for a replan at once (answered with this step's other requests)."""
        self.requests.append((reason, drone, detail, None))

    def take_requests(self) -> list[Request]:
        """This step's requests, handed over once."""
        requests, self.requests = self.requests, []
        return requests

    def plan_changed(self) -> None:
        """A new plan is flown: the robustness trigger is armed again."""
        self.armed = True

    def delays_answered(self, drones: set[str]) -> None:
        """A replan knew about these drones' delays: they need no trigger of their own."""
        self.delay_triggered |= drones

    def fire(self, k: int, event: ScriptedEvent) -> None:
        """Apply a scripted event; lost drones, obstacles and tasks request a replan."""
        s = self.state
        t = k * s.h
        s.fired.append(event)
        what = event.what
        if s.progress:
            s.progress(f"t = {t:g} s: event {what.to_dict()}")
        if isinstance(what, LostDrone):
            s.lost_at[what.drone] = t
            self.request("lost", what.drone, f"{what.drone} lost")
        elif isinstance(what, DelayedDrone):
            if what.drone not in s.lost_at:
                i = s.index[what.drone]
                s.hold[what.drone] = (t, t + what.duration_s, s.p[i].copy())
                self.delay_triggered.discard(what.drone)
        elif isinstance(what, NewObstacle | ObstacleOnPath):
            if isinstance(what, ObstacleOnPath):
                if what.drone not in s.ref:
                    return
                what = self._on_path(k, what)
                s.fired[-1] = ScriptedEvent(event.time_s, what)
            s.obstacles.append((what, t))
            self.request("obstacle", None, f"obstacle {what.name} appeared")
        elif isinstance(what, NewPylon):
            s.pylons.append((what, t))
            self.request("task_added", None, f"task {what.name} added")
        else:
            s.gusts.append((what, t))

    def _on_path(self, k: int, where: ObstacleOnPath) -> NewObstacle:
        """The box centred on the drone's current reference at ``at_time_s``, or, if that
        would put it on the drone (closer than ζ to where it is now, as when it hovers
        for a task), at the first later reference point that is not: a box ahead."""
        s = self.state
        i, h = s.index[where.drone], where.half_size_m
        zeta = s.mission.robustness_threshold
        k_at = round(where.at_time_s / s.h)
        centre = s.reference(where.drone, k_at)[0]
        for k_on in range(k_at, s.K + 1):
            c = s.reference(where.drone, k_on)[0]
            if box_clearance(s.p[i], c - h, c + h) >= zeta:
                centre = c
                if k_on > k_at and s.progress:
                    s.progress(
                        f"t = {k * s.h:g} s: {where.name} moved to {where.drone}'s path at "
                        f"{k_on * s.h:g} s (at {where.at_time_s:g} s it would be on it)"
                    )
                break
        return NewObstacle(where.name, vec3(tuple(centre - h)), vec3(tuple(centre + h)))

    def check_delays(self, t: float) -> None:
        """Request a replan for each drone held for ``delay_s`` or more (once per hold)."""
        s = self.state
        for name, (start, until, _) in sorted(s.hold.items()):
            if (
                name not in self.delay_triggered
                and name not in s.lost_at
                and until > t
                and t - start >= s.scenario.triggers.delay_s - 1e-9
            ):
                self.delay_triggered.add(name)
                self.request("delay", name, f"{name} held for {t - start:g} s")

    def robustness(self, k: int, last_replan_s: float) -> Request | None:
        """The robustness trigger at step ``k``: a request when ρ̂ has just fallen below
        the threshold and the last replan was at least ``min_interval_s`` ago."""
        s = self.state
        t = k * s.h
        if (
            (k - s.k_start) % s.m != 0
            or s.pending is not None
            or (k - s.k_start) % self.monitor_every != 0
        ):
            return None
        rho = self.monitor.predicted_robustness(k)
        self.monitored.append((t, rho))
        recent = t - last_replan_s < s.scenario.triggers.min_interval_s - 1e-9
        if rho >= self.threshold:
            self.armed = True
        elif self.armed and not recent:
            self.armed = False
            return (
                "robustness",
                None,
                f"predicted robustness {rho:.4g} below {self.threshold:g}",
                rho,
            )
        return None
