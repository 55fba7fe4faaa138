"""What a simulation produced: triggers, replans, warnings and the flown trace."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec, JsonWritten, encode, meta
from stlmission.maths.braking import BrakeReference
from stlmission.model.endurance import Airborne
from stlmission.model.labels import TaskWindow
from stlmission.model.plan import Plan, ReplanAttempt, ReplanWarning
from stlmission.model.verdict import compared, is_satisfied, is_within_margin, verdict
from stlmission.simulation.scenario import Scenario, ScriptedEvent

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


def _reasons(reasons: tuple[str, ...], record: ReplanRecord) -> list[str]:
    return list(reasons or (record.reason,))


def _impossible(tasks: dict[str, str], record: ReplanRecord) -> list[dict[str, str]]:
    return [{"task": k, "reason": v} for k, v in tasks.items()]


def _braking(braking: dict[str, BrakeReference], record: ReplanRecord) -> list[dict[str, Any]]:
    return [{"drone": n, **b.to_dict()} for n, b in sorted(braking.items())]


@dataclass(frozen=True, eq=False)
class ReplanRecord(JsonWritten):
    """One replan of a simulation: an item of ``replans`` in sim.json (written by the
    artefact codec, not read back).

    ``windows`` and ``drones`` (name and waypoints) come from the adopted ``plan`` and
    are empty when the replan failed; ``reasons`` lists every trigger the replan answers
    (``reason`` alone when none was merged).
    """

    trigger_time_s: float
    start_time_s: float
    reason: str
    robustness_before: float | None
    robustness_after: float | None
    satisfied: bool
    done_tasks: tuple[str, ...]
    lost_drones: tuple[str, ...]
    impossible_tasks: dict[str, str] = field(metadata=meta(encode=_impossible))
    error: str | None
    plan: Plan | None = field(metadata=meta(skip=True))
    wall_s: float = field(metadata=meta(skip=True))
    superseded: bool = False
    reasons: tuple[str, ...] = field(default=(), metadata=meta(encode=_reasons))
    attempts: tuple[ReplanAttempt, ...] = ()
    warning: ReplanWarning | None = None
    braking: dict[str, BrakeReference] = field(default_factory=dict, metadata=meta(encode=_braking))
    #: The new plan within margin (``satisfied``: its robustness >= 0), every task possible.
    within_margin: bool = False

    #: Written after the fields, from the adopted plan.
    __json_derived__ = ("windows", "drones")

    @property
    def windows(self) -> tuple[TaskWindow, ...]:
        """The adopted plan's task windows (none if the replan failed)."""
        return () if self.plan is None else self.plan.windows

    @property
    def drones(self) -> list[dict[str, Any]]:
        """The adopted plan's drones, name and waypoints (none if the replan failed)."""
        if self.plan is None:
            return []
        return [{"name": d.name, "waypoints": encode(d.waypoints)} for d in self.plan.drones]


@dataclass(frozen=True)
class SimulationWarning(JsonCodec):
    """Something the operator must know when it happens (``kind``: ``below_threshold``,
    a replan adopted below ζ; ``braking``, a drone braked during a replan's latency;
    ``replan_failed``; ``diverged``, the plant lost control of a drone)."""

    time_s: float
    kind: str
    drone: str | None
    message: str


def _encode_drones(positions: dict[str, FloatArray], sim: SimulationResult) -> list[Any]:
    return [
        {
            "name": name,
            "lost_at_s": sim.lost_at.get(name),
            "samples": {"t": sim.times, "p": positions[name], "v": sim.velocities[name]},
        }
        for name in positions
    ]


def _encode_clauses(clauses: tuple[tuple[str, float], ...], sim: SimulationResult) -> Any:
    return [{"name": n, "robustness": v} for n, v in clauses]


@dataclass(frozen=True, eq=False)
class SimulationResult(JsonWritten):
    """What ``simulate`` produced: the body of ``sim.json``, written by the artefact
    codec (not read back). ``drones`` holds each drone's flown samples (``times``,
    ``positions``, ``velocities``) and loss time, ``final`` the verdict on the flown trace.
    """

    mission: str
    scenario: Scenario
    seed: int
    replanning: bool
    step_s: float
    sample_period_s: float
    times: FloatArray = field(metadata=meta(skip=True))
    positions: dict[str, FloatArray] = field(metadata=meta(key="drones", encode=_encode_drones))
    velocities: dict[str, FloatArray] = field(metadata=meta(skip=True))
    lost_at: dict[str, float] = field(metadata=meta(skip=True))
    events: tuple[ScriptedEvent, ...]
    triggers: tuple[TriggerRecord, ...]
    replans: tuple[ReplanRecord, ...]
    final_robustness: float = field(metadata=meta(group="final", key="robustness"))
    final_clauses: tuple[tuple[str, float], ...] = field(
        metadata=meta(group="final", key="clauses", encode=_encode_clauses)
    )
    excluded_tasks: tuple[str, ...] = field(metadata=meta(group="final"))
    timings: dict[str, float]
    threshold: float = field(metadata=meta(group="final", key="robustness_threshold"))
    #: Each drone (not lost) with an ``endurance_s``: its airborne time on the flown samples.
    endurance: tuple[Airborne, ...] = field(default=(), metadata=meta(group="final"))
    warnings: tuple[SimulationWarning, ...] = ()
    plant: dict[str, Any] = field(default_factory=lambda: {"model": "point-mass"})
    #: (t, predicted robustness ρ̂) at every check of the monitor (for the figures; not
    #: in sim.json).
    monitored: tuple[tuple[float, float], ...] = field(default=(), metadata=meta(skip=True))
    #: The plan the simulation started from (for the figures).
    first_plan: Plan | None = field(default=None, metadata=meta(skip=True))

    #: The verdict and its description, written in ``final`` beside the fields there.
    __json_derived__ = ("final.satisfied", "final.within_margin", "final.evaluated")

    @property
    def overruns(self) -> tuple[Airborne, ...]:
        """The drones back home for good only after their endurance (or never)."""
        return tuple(a for a in self.endurance if not a.passed)

    @property
    def satisfied(self) -> bool:
        """The flown trace satisfies the evaluated formula (robustness >= 0) and no drone
        overran its endurance."""
        return is_satisfied(self.final_robustness) and not self.overruns

    @property
    def within_margin(self) -> bool:
        """Its robustness is still at least ζ and no drone overran its endurance
        (``simulate`` exits 0 only then)."""
        return is_within_margin(self.final_robustness, self.threshold) and not self.overruns

    def verdict(self) -> str:
        """'satisfied and within margin', 'satisfied but not within margin' or 'NOT
        satisfied' (:mod:`stlmission.model.verdict`)."""
        return verdict(self.satisfied, self.within_margin)

    def _worst(self) -> tuple[str, float] | None:
        return min(self.final_clauses, key=lambda c: c[1]) if self.final_clauses else None

    def failure(self) -> str | None:
        """Why the flown trace is not within margin, naming the worst clause (``None``:
        it is)."""
        if self.within_margin:
            return None
        rho = compared(self.final_robustness, self.threshold)
        text = f"the flown trace is {self.verdict()}: {rho}"
        worst = self._worst()
        if worst is not None and worst[1] < self.threshold:
            text += f"; worst clause {worst[0]} at {worst[1]:.4g}"
        return "; ".join([text, *(a.text() for a in self.overruns)])

    def summary(self) -> str:
        done = [r for r in self.replans if r.error is None]
        times = ", ".join(f"{r.wall_s:.2f}" for r in done)
        worst = self._worst()
        shown = worst is not None and not self.within_margin
        tail = f"; worst clause {worst[0]} ({worst[1]:.4g})" if worst and shown else ""
        excluded = (
            f"; excluded as impossible: {', '.join(self.excluded_tasks)}"
            if self.excluded_tasks
            else ""
        )
        warned = f"; {len(self.warnings)} warning(s)" if self.warnings else ""
        warned += "".join(f"; {a.text()}" for a in self.overruns)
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
            f"{'on' if self.replanning else 'off'}{plant}): flown trace {self.verdict()}, "
            f"robustness {self.final_robustness:.4g} (ζ {self.threshold:g}); "
            f"{len(self.triggers)} triggers, {len(done)} replans"
            + (f" ({times} s)" if done else "")
            + excluded
            + warned
            + tail
        )

    @property
    def evaluated(self) -> str:
        """What ``final`` evaluates, in words (:data:`FINAL_DESCRIPTION`)."""
        return FINAL_DESCRIPTION


FINAL_DESCRIPTION = (
    "exact robustness, on the flown samples every sample_period_s from the first plan's "
    "start to horizon_s, of the mission formula with: a lost drone's workspace, obstacle "
    "and separation clauses only until it was lost and no home clause; tasks declared "
    "impossible by a replan left out; 'out of' every new obstacle from its appearance; "
    "every added task within [its addition, horizon_s - dwell_s]; a lost drone's samples "
    "after its loss far outside the workspace"
)
