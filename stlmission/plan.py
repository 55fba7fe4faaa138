"""The plan: every drone's trajectory, the formula it was optimised for, and its robustness.

``plan.json`` is read by external tools, so these names are stable (documented in the
README): top-level ``robustness`` (exact robustness of the full mission formula),
``satisfied`` (bool), ``formula`` (text, parseable by :mod:`stlmission.stl`),
``regions`` (the named boxes and segments the formula refers to), and per drone
``drones[i].name``, ``drones[i].limits``, ``drones[i].waypoints.segment_time_s``,
``drones[i].waypoints.start_time_s``, ``drones[i].waypoints.positions`` ((N+1)×3, m) and
``drones[i].waypoints.velocities`` ((N+1)×3, m/s), from which anyone can rebuild the
trajectory with the primitive of :mod:`stlmission.dynamics`. ``drones[i].samples``
holds the same trajectory sampled every ``sample_period_s`` (t, p, v, a) for tools that
do not want to implement the primitive; it is derived, and ignored on reading.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stlmission.dynamics import Limits, Waypoints
from stlmission.scene import Scene
from stlmission.spec import ClauseLabel


@dataclass(frozen=True)
class TaskWindow:
    """When and by whom a task is done, as planned (``reversed``: scan end → start)."""

    task: str
    kind: str
    drone: str
    start_s: float
    end_s: float
    reversed: bool = False

    def to_dict(self) -> dict[str, Any]:
        return {
            "task": self.task,
            "kind": self.kind,
            "drone": self.drone,
            "start_s": self.start_s,
            "end_s": self.end_s,
            "reversed": self.reversed,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> TaskWindow:
        return cls(d["task"], d["kind"], d["drone"], d["start_s"], d["end_s"], d["reversed"])


@dataclass(frozen=True)
class DronePlan:
    """One drone's limits and trajectory."""

    name: str
    limits: Limits
    waypoints: Waypoints

    def to_dict(self, sample_period_s: float) -> dict[str, Any]:
        samples = self.waypoints.sample(sample_period_s)
        return {
            "name": self.name,
            "limits": {
                "max_velocity_mps": list(self.limits.max_velocity_mps),
                "max_acceleration_mps2": list(self.limits.max_acceleration_mps2),
            },
            "waypoints": self.waypoints.to_dict(),
            "samples": {
                "period_s": sample_period_s,
                "t": samples.t,
                "p": samples.p,
                "v": samples.v,
                "a": samples.a,
            },
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> DronePlan:
        lim = d["limits"]
        return cls(
            d["name"],
            Limits(tuple(lim["max_velocity_mps"]), tuple(lim["max_acceleration_mps2"])),
            Waypoints.from_dict(d["waypoints"]),
        )


@dataclass(frozen=True)
class SolverStats:
    """What the trajectory optimiser reported."""

    name: str
    status: str
    success: bool
    iterations: int
    objective: float | None

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "status": self.status,
            "success": self.success,
            "iterations": self.iterations,
            "objective": self.objective,
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> SolverStats:
        return cls(d["name"], d["status"], d["success"], d["iterations"], d["objective"])


@dataclass(frozen=True)
class Plan:
    """A refined multi-drone plan and its certificate.

    ``robustness`` is the exact (classic) robustness of the full mission formula,
    ``formula``, evaluated on samples every ``sample_period_s``; ``satisfied`` is
    ``robustness >= threshold`` and a converged solver. ``initial_robustness`` is the
    same measure for the allocation's initial guess, for comparison.

    ``clauses`` names the formula's top-level operands in order (name, kind, drone and,
    for a home clause, the time from which the drone stays home; see
    :func:`stlmission.spec.fixed_spec`). Plans before schema 1.5 have none: their
    formula is the mission spec of :func:`stlmission.spec.build_spec`.
    """

    scene: Scene
    mode: str
    formula: str
    regions: dict[str, Any]
    windows: tuple[TaskWindow, ...]
    drones: tuple[DronePlan, ...]
    sample_period_s: float
    robustness: float
    threshold: float
    satisfied: bool
    initial_robustness: float
    smooth_robustness: float | None
    solver: SolverStats
    reason: str | None = None
    timings: dict[str, float] = field(default_factory=dict, compare=False)
    clauses: tuple[ClauseLabel, ...] = ()

    def drone(self, name: str) -> DronePlan:
        for d in self.drones:
            if d.name == name:
                return d
        raise KeyError(name)

    def summary(self) -> str:
        verdict = "satisfied" if self.satisfied else f"NOT satisfied ({self.reason})"
        return (
            f"plan {verdict}: robustness {self.robustness:.4g} (threshold {self.threshold:g}, "
            f"initial guess {self.initial_robustness:.4g}); {self.solver.name} "
            f"{self.solver.status} after {self.solver.iterations} iterations"
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "scene": self.scene.to_dict(),
            "mode": self.mode,
            "formula": self.formula,
            "regions": self.regions,
            "windows": [w.to_dict() for w in self.windows],
            "drones": [d.to_dict(self.sample_period_s) for d in self.drones],
            "sample_period_s": self.sample_period_s,
            "robustness": self.robustness,
            "robustness_threshold": self.threshold,
            "satisfied": self.satisfied,
            "initial_robustness": self.initial_robustness,
            "smooth_robustness": self.smooth_robustness,
            "solver": self.solver.to_dict(),
            "reason": self.reason,
            "timings": self.timings,
            "clauses": [c.to_dict() for c in self.clauses],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any], source: str = "<plan>") -> Plan:
        return cls(
            scene=Scene.from_dict(d["scene"], source),
            mode=d["mode"],
            formula=d["formula"],
            regions=d["regions"],
            windows=tuple(TaskWindow.from_dict(w) for w in d["windows"]),
            drones=tuple(DronePlan.from_dict(x) for x in d["drones"]),
            sample_period_s=d["sample_period_s"],
            robustness=d["robustness"],
            threshold=d["robustness_threshold"],
            satisfied=d["satisfied"],
            initial_robustness=d["initial_robustness"],
            smooth_robustness=d["smooth_robustness"],
            solver=SolverStats.from_dict(d["solver"]),
            reason=d["reason"],
            timings=d.get("timings", {}),
            clauses=tuple(ClauseLabel.from_dict(c) for c in d.get("clauses", ())),
        )
