"""What a plan is certified against: the specification rebuilt from its embedded scene.

A plan carries its formula as text and its regions as boxes, for other tools to read;
both are editable, so the certificate (``stlmission report``) never trusts them. It
rebuilds the specification with :func:`stlmission.spec.plan_spec` from the scene
embedded in the plan (itself checked against the hash in the plan's provenance when the
document is read), its windows and its clause labels: the allocation fixed into the
mission spec (:func:`stlmission.spec.fixed_spec`), or the mission spec itself for plans
before schema 1.5. Windows and returns need no trust: any windows inside the tasks' ◇
intervals and any return (clipped to :math:`T_N - T_{hold}`) give clauses that imply
the mission's own. It refuses a plan whose formula, clause labels, regions, limits,
threshold or grid (sample period, segment time) differ from what it rebuilt (the
mission's :attr:`~stlmission.model.mission.SolverSettings.grid`, read once here and passed to
:func:`~stlmission.spec.plan_spec`): that plan was edited, or made by another version of
the spec builder, and a certificate of it would certify something else.

A mismatch is an :class:`~stlmission.kernel.errors.ArtefactError`, exit 2 (bad input), not
exit 4: exit 4 says "this mission's plan misses its spec", a statement about the
mission that a tampered file does not support.
"""

from __future__ import annotations

import math
from typing import Any, NoReturn

from stlmission.kernel.errors import ArtefactError, SpecError
from stlmission.maths.stl import And, parse
from stlmission.model.plan import Plan
from stlmission.spec import MissionSpec, plan_spec

_RTOL = 1e-7  # artefacts round floats to 11 significant digits


def certified_spec(plan: Plan, source: str = "plan") -> MissionSpec:
    """The mission specification of ``plan``, rebuilt from its scene and cross-checked.

    Raises
    ------
    ArtefactError
        The plan's formula, regions, drone limits, threshold, sample period or segment
        time are not those of its embedded mission (the message names the first
        difference).
    """
    mission = plan.scene.mission
    grid = mission.solver.grid

    def fail(field: str, detail: str) -> NoReturn:
        raise ArtefactError(
            f"{source}: $.{field}: {detail}, unlike the plan's own mission and scene "
            "(the file was edited, or made by another version): re-run refine"
        )

    try:  # the allocation-fixed spec (plans >= 1.5), see plan_spec
        spec = plan_spec(plan, grid)
    except SpecError as exc:
        fail("windows", str(exc))
    if plan.clauses and not same_tree(plan.clauses, spec.labels()):
        fail("clauses", "names, kinds or drones differ from the spec's clauses")
    claimed = parse(plan.formula, source=f"{source} $.formula")
    operands = claimed.operands if isinstance(claimed, And) else (claimed,)
    for clause in spec.clauses:
        if not any(same_tree(clause.formula, op) for op in operands):
            fail("formula", f"clause {clause.name} is missing or changed")
    if len(operands) != len(spec.clauses) or not same_tree(spec.formula, claimed):
        fail("formula", f"{len(operands)} clauses instead of {len(spec.clauses)}")
    rebuilt = spec.regions_dict()
    written = plan.regions_dict()
    for kind in sorted(set(rebuilt) | set(written)):
        ours, theirs = rebuilt.get(kind, {}), written.get(kind, {})
        if not isinstance(ours, dict) or not isinstance(theirs, dict):
            if not same_tree(ours, theirs):
                fail(f"regions.{kind}", "differs")
            continue
        for name in sorted(set(ours) | set(theirs)):
            if not same_tree(ours.get(name), theirs.get(name)):
                detail = "differs" if name in ours else "is not a mission region"
                fail(f"regions.{kind}.{name}", detail if name in theirs else "is missing")
    if not math.isclose(plan.threshold, mission.robustness_threshold, rel_tol=_RTOL):
        fail("robustness_threshold", f"{plan.threshold:g} != {mission.robustness_threshold:g}")
    if not math.isclose(plan.sample_period_s, grid.period_s, rel_tol=_RTOL):
        fail("sample_period_s", f"{plan.sample_period_s:g} s instead of {grid.period_s:g} s")
    fleet = {d.name: d for d in mission.fleet}
    for i, d in enumerate(plan.drones):
        if d.name not in fleet:
            fail(f"drones[{i}].name", f"{d.name!r} is not in the fleet")
        T = d.waypoints.segment_time_s
        if not math.isclose(T, grid.segment_time_s, rel_tol=_RTOL):
            where = f"drones[{i}].waypoints.segment_time_s"
            fail(where, f"{T:g} s instead of {grid.segment_time_s:g} s")
        expected = fleet[d.name].limits
        if not same_tree(d.limits, expected):
            fail(f"drones[{i}].limits", f"{d.limits} instead of the fleet's {expected}")
    return spec


def same_tree(a: Any, b: Any) -> bool:
    """Structural equality of formulas/JSON values; floats equal to 1e-7 relative."""
    import dataclasses

    if isinstance(a, bool) or isinstance(b, bool):
        return a is b
    if isinstance(a, (int, float)) and isinstance(b, (int, float)):
        return math.isclose(a, b, rel_tol=_RTOL, abs_tol=1e-9)
    if isinstance(a, (list, tuple)) and isinstance(b, (list, tuple)):
        return len(a) == len(b) and all(same_tree(x, y) for x, y in zip(a, b))
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(same_tree(a[k], b[k]) for k in a)
    if dataclasses.is_dataclass(a) and type(a) is type(b):
        return all(same_tree(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))
    return bool(a == b)
