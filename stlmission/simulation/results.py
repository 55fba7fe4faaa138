"""What a simulation produced: triggers, replans, warnings and the flown trace."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from stlmission._types import FloatArray
from stlmission.artefacts.codec import JsonCodec, encode
from stlmission.braking import BrakeReference
from stlmission.simulation.scenario import Scenario, ScriptedEvent

if TYPE_CHECKING:
    from stlmission.plan import Plan, ReplanAttempt, ReplanWarning

Progress = Callable[[str], None]


# ---------------------------------------------------------------------- the result


@dataclass(frozen=True)
class TriggerRecord(JsonCodec):
    time_s: float
    reason: str
    drone: str | None
    detail: str
    predicted_robustness: float | None
    acted: bool


@dataclass(frozen=True, eq=False)
class ReplanRecord:
    trigger_time_s: float
    start_time_s: float
    reason: str
    robustness_before: float | None
    robustness_after: float | None
    satisfied: bool
    done_tasks: tuple[str, ...]
    lost_drones: tuple[str, ...]
    impossible_tasks: dict[str, str]
    error: str | None
    plan: Plan | None
    wall_s: float
    superseded: bool = False
    reasons: tuple[str, ...] = ()
    attempts: tuple[ReplanAttempt, ...] = ()
    warning: ReplanWarning | None = None
    braking: dict[str, BrakeReference] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "trigger_time_s": self.trigger_time_s,
            "start_time_s": self.start_time_s,
            "reason": self.reason,
            "reasons": list(self.reasons or (self.reason,)),
            "robustness_before": self.robustness_before,
            "robustness_after": self.robustness_after,
            "satisfied": self.satisfied,
            "done_tasks": list(self.done_tasks),
            "lost_drones": list(self.lost_drones),
            "impossible_tasks": [
                {"task": k, "reason": v} for k, v in self.impossible_tasks.items()
            ],
            "error": self.error,
            "superseded": self.superseded,
            "attempts": encode(self.attempts),
            "warning": encode(self.warning),
            "braking": [{"drone": n, **b.to_dict()} for n, b in sorted(self.braking.items())],
            "windows": [],
            "drones": [],
        }
        if self.plan is not None:
            out["windows"] = encode(self.plan.windows)
            out["drones"] = [
                {"name": d.name, "waypoints": encode(d.waypoints)} for d in self.plan.drones
            ]
        return out


@dataclass(frozen=True)
class SimulationWarning(JsonCodec):
    """Something the operator must know when it happens (``kind``: ``below_threshold``,
    a replan adopted below ζ; ``braking``, a drone braked during a replan's latency;
    ``replan_failed``; ``diverged``, the plant lost control of a drone)."""

    time_s: float
    kind: str
    drone: str | None
    message: str


@dataclass(frozen=True, eq=False)
class SimulationResult:
    """What ``simulate`` produced: the body of ``sim.json`` (see :meth:`to_dict`)."""

    mission: str
    scenario: Scenario
    seed: int
    replanning: bool
    step_s: float
    sample_period_s: float
    times: FloatArray
    positions: dict[str, FloatArray]
    velocities: dict[str, FloatArray]
    lost_at: dict[str, float]
    events: tuple[ScriptedEvent, ...]
    triggers: tuple[TriggerRecord, ...]
    replans: tuple[ReplanRecord, ...]
    final_robustness: float
    final_clauses: tuple[tuple[str, float], ...]
    excluded_tasks: tuple[str, ...]
    timings: dict[str, float]
    warnings: tuple[SimulationWarning, ...] = ()
    plant: dict[str, Any] = field(default_factory=lambda: {"model": "point-mass"})

    @property
    def satisfied(self) -> bool:
        return self.final_robustness >= 0.0

    def summary(self) -> str:
        done = [r for r in self.replans if r.error is None]
        times = ", ".join(f"{r.wall_s:.2f}" for r in done)
        verdict = "satisfied" if self.satisfied else "NOT satisfied"
        worst = min(self.final_clauses, key=lambda c: c[1]) if self.final_clauses else None
        tail = f"; worst clause {worst[0]} ({worst[1]:.4g})" if worst and not self.satisfied else ""
        excluded = (
            f"; excluded as impossible: {', '.join(self.excluded_tasks)}"
            if self.excluded_tasks
            else ""
        )
        warned = f"; {len(self.warnings)} warning(s)" if self.warnings else ""
        plant = ""
        if self.plant["model"] == "rotorpy":
            most = max(self.plant["tracking_error"], key=lambda e: e["max_m"])
            plant = (
                f", on rotorpy's {self.plant['vehicle']['name']} in wind "
                f"{self.plant['wind']['spec']}, max tracking error {most['max_m']:.3g} m "
                f"({most['drone']})"
            )
        return (
            f"simulation {self.scenario.name!r} (seed {self.seed}, replanning "
            f"{'on' if self.replanning else 'off'}{plant}): flown trace {verdict}, robustness "
            f"{self.final_robustness:.4g}; {len(self.triggers)} triggers, {len(done)} replans"
            + (f" ({times} s)" if done else "")
            + excluded
            + warned
            + tail
        )

    def to_dict(self) -> dict[str, Any]:
        return {
            "mission": self.mission,
            "scenario": self.scenario.to_dict(),
            "seed": self.seed,
            "replanning": self.replanning,
            "step_s": self.step_s,
            "sample_period_s": self.sample_period_s,
            "plant": self.plant,
            "drones": [
                {
                    "name": name,
                    "lost_at_s": self.lost_at.get(name),
                    "samples": {
                        "t": self.times,
                        "p": self.positions[name],
                        "v": self.velocities[name],
                    },
                }
                for name in self.positions
            ],
            "events": [e.to_dict() for e in self.events],
            "triggers": encode(self.triggers),
            "replans": [r.to_dict() for r in self.replans],
            "warnings": encode(self.warnings),
            "final": {
                "robustness": self.final_robustness,
                "satisfied": self.satisfied,
                "evaluated": FINAL_DESCRIPTION,
                "excluded_tasks": list(self.excluded_tasks),
                "clauses": [{"name": n, "robustness": v} for n, v in self.final_clauses],
            },
            "timings": self.timings,
        }


FINAL_DESCRIPTION = (
    "exact robustness, on the flown samples every sample_period_s from the first plan's "
    "start to horizon_s, of the mission formula with: a lost drone's workspace, obstacle "
    "and separation clauses only until it was lost and no home clause; tasks declared "
    "impossible by a replan left out; 'out of' every new obstacle from its appearance; "
    "every added task within [its addition, horizon_s - dwell_s]; a lost drone's samples "
    "after its loss far outside the workspace"
)
