"""Clause labelling and exact evaluation: each top-level clause's robustness, worst time,
drones and robustness profile (see :mod:`stlmission.report` for the binding-path rule).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.certificate import certified_spec
from stlmission.kernel._types import FloatArray
from stlmission.maths.stl import (
    Always,
    And,
    Eventually,
    Formula,
    Next,
    Or,
    Predicate,
    interval_samples,
    robustness_signals,
)
from stlmission.model.labels import ClauseKind
from stlmission.model.plan import Plan
from stlmission.model.verdict import is_satisfied, is_within_margin
from stlmission.report.results import ClauseResult, _finite_or_none
from stlmission.spec import build_spec, certify, plan_trace


@dataclass(frozen=True)
class ClauseProfile:
    """A clause's robustness over time, for plots.

    ``values[i]`` is the robustness the clause's outermost temporal operator sees at
    ``times[i]``: the operand of a ``G`` (its minimum is the clause's robustness) or of
    an ``F`` (its maximum is), combined across ``&``/``|`` by min/max. NaN where the
    clause does not look.
    """

    name: str
    kind: str
    drone: str | None
    robustness: float
    times: FloatArray
    values: FloatArray


@dataclass(frozen=True)
class ClauseEvaluation:
    """Exact robustness of the plan's formula, clause by clause, with the signals.

    ``robustness`` is the certified one between samples (:func:`stlmission.spec.certify`)
    on the plan's own trajectories, ``sampled_robustness`` the one at the samples; on a
    given (e.g. flown) trace, which is known at its samples only, both are the sampled
    value.
    """

    robustness: float
    clauses: tuple[ClauseResult, ...]
    profiles: tuple[ClauseProfile, ...]
    sampled_robustness: float


@dataclass(frozen=True)
class _Labelled:
    name: str
    kind: ClauseKind
    drone: str | None
    formula: Formula


def _label_clauses(plan: Plan, formula: Formula) -> tuple[list[_Labelled], list[str]]:
    """The plan formula's top-level operands, named after the plan's clause labels.

    A plan since schema 1.5 names its clauses beside its formula (``Plan.clauses``,
    checked against the rebuilt spec by the certificate), so labelling is a zip. Older
    plans carry none: their operands are matched to the clauses of the spec rebuilt
    from the scene with the float-tolerant :func:`_same`.
    """
    operands = formula.operands if isinstance(formula, And) else (formula,)
    if plan.clauses and len(plan.clauses) == len(operands):
        return [_Labelled(c.name, c.kind, c.drone, op) for c, op in zip(plan.clauses, operands)], []
    return _match_clauses(plan, operands)


def _match_clauses(plan: Plan, operands: tuple[Formula, ...]) -> tuple[list[_Labelled], list[str]]:
    """Labels of a plan without clause labels (before schema 1.5), matched by formula."""
    notes: list[str] = []
    clauses: list[Any] = []
    try:
        clauses = list(build_spec(plan.scene).clauses)
    except Exception as exc:  # labels are a convenience, never fatal
        notes.append(f"clause names unavailable: {type(exc).__name__}: {exc}")
    labelled = []
    unmatched = 0
    for i, op in enumerate(operands):
        # The spec's clause at the same position is almost always the one.
        order = ([clauses[i]] if i < len(clauses) else []) + clauses
        match = next((c for c in order if _same(c.formula, op)), None)
        if match is not None:
            name, kind, drone = match.name, match.kind, match.drone
        else:
            unmatched += 1
            drones = _drones_of(op)
            name, kind = f"clause_{i + 1}", ClauseKind.EXTRA
            drone = drones[0] if len(drones) == 1 else None
        labelled.append(_Labelled(name, kind, drone, op))
    if clauses and unmatched:
        notes.append(
            f"{unmatched} clause(s) of the plan's formula are not in the spec rebuilt from its "
            "scene; they are reported as 'extra'"
        )
    return labelled, notes


def _same(a: Any, b: Any) -> bool:
    """Structural equality of formula trees, floats compared to 1e-7 relative.

    The spec rebuilt from the scene stored in plan.json differs from the plan's own
    formula in the last digits (the artefact rounds floats), so clauses are matched
    with this tolerance rather than by exact equality.
    """
    if type(a) is not type(b):
        return False
    if isinstance(a, float):
        return math.isclose(a, b, rel_tol=1e-7, abs_tol=1e-9)
    if isinstance(a, tuple):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b))
    if dataclasses.is_dataclass(a):
        return all(_same(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    return bool(a == b)


def _drones_of(node: Formula) -> tuple[str, ...]:

    names: dict[str, None] = {}
    for sub in node.subformulas():
        if isinstance(sub, Predicate):
            names.update(dict.fromkeys(sub.drones()))
    return tuple(names)


def _binding_path(
    node: Formula, index: int, signals: dict[Formula, FloatArray], dt: float
) -> tuple[int, tuple[str, ...]]:
    """Sample index of the worst point (see the module docstring) and its drones."""
    worst: int | None = None
    while True:
        if isinstance(node, And | Or):
            values = [signals[c][index] for c in node.operands]
            pick = int(np.argmin(values)) if isinstance(node, And) else int(np.argmax(values))
            node = node.operands[pick]
        elif isinstance(node, Always | Eventually):
            a_idx, b_idx = interval_samples(node.interval, dt)
            child = signals[node.child]
            window = child[index + a_idx : min(index + b_idx, len(child) - 1) + 1]
            offset = int(np.argmin(window)) if isinstance(node, Always) else int(np.argmax(window))
            index = index + a_idx + offset
            if worst is None:
                worst = index
            node = node.child
        elif isinstance(node, Next):
            index += 1
            node = node.child
        else:
            break
    drones = node.drones() if isinstance(node, Predicate) else _drones_of(node)
    return (index if worst is None else worst), drones


def _profile(node: Formula, signals: dict[Formula, FloatArray], n: int, dt: float) -> FloatArray:

    out = np.full(n, np.nan)
    if isinstance(node, Always | Eventually):
        a_idx, b_idx = interval_samples(node.interval, dt)
        child = signals[node.child]
        hi = min(b_idx, len(child) - 1)
        out[a_idx : hi + 1] = child[a_idx : hi + 1]
        return out
    if isinstance(node, And | Or):
        parts = [_profile(c, signals, n, dt) for c in node.operands]
        combine = np.fmin if isinstance(node, And) else np.fmax
        result = parts[0]
        for part in parts[1:]:
            result = combine(result, part)
        return result
    signal = signals[node]
    out[: len(signal)] = signal
    return out


def evaluate_clauses(
    plan: Plan, source: str = "plan", trace: Any = None
) -> tuple[ClauseEvaluation, list[str]]:
    """Exact robustness of the plan's specification and of each of its top-level clauses.

    The specification is rebuilt from the plan's scene
    (:func:`stlmission.certificate.certified_spec`), never taken from the plan's
    editable ``formula``/``regions``, which must agree with it.

    On the plan's own trace, or on ``trace`` (an :class:`~stlmission.maths.stl.Trace` of the
    same drones, e.g. a flown one on the plan's sample grid). Returns the evaluation and
    notes (e.g. clauses the spec does not know).

    Raises
    ------
    ArtefactError
        The plan's formula or regions differ from the rebuilt specification.
    SpecError
        The formula does not parse, names an unknown region, or its horizon exceeds
        the plan's trajectories.
    """
    spec = certified_spec(plan, source)
    formula = spec.formula
    env = spec.environment
    certificate = None
    if trace is None:
        trace = plan_trace(plan)
        trajectories = {d.name: d.waypoints for d in plan.drones}
        headings = {d.name: d.heading for d in plan.drones if d.heading is not None}
        certificate = certify(
            spec, trajectories, plan.sample_period_s, headings, plan.scene, plan.windows
        )
    signals = robustness_signals(formula, trace, env)
    between = {c.clause.formula: c.continuous for c in (certificate.clauses if certificate else ())}
    labelled, notes = _label_clauses(plan, formula)
    dt = trace.dt
    times = trace.times()
    results = []
    profiles = []
    for item in labelled:
        sampled = float(signals[item.formula][0])
        rho = between.get(item.formula, sampled)
        index, drones = _binding_path(item.formula, 0, signals, dt)
        results.append(
            ClauseResult(
                item.name,
                item.kind,
                item.drone,
                drones,
                _finite_or_none(rho),
                is_satisfied(rho),
                float(times[index]),
                _finite_or_none(sampled),
                is_within_margin(rho, plan.threshold),
            )
        )
        profiles.append(
            ClauseProfile(
                item.name,
                item.kind,
                item.drone,
                rho,
                times,
                _profile(item.formula, signals, trace.n_samples, dt),
            )
        )
    sampled_root = float(signals[formula][0])
    root = certificate.continuous if certificate is not None else sampled_root
    return ClauseEvaluation(root, tuple(results), tuple(profiles), sampled_root), notes


def clause_profiles(plan: Plan) -> tuple[ClauseProfile, ...]:
    """Each clause's robustness over time (see :class:`ClauseProfile`)."""
    return evaluate_clauses(plan)[0].profiles
