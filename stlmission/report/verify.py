"""The report itself: :func:`make_report` runs the clause evaluation and the checks and
states the verdict with its first reason.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from stlmission.camera.coverage import TaskCoverage, plan_coverage
from stlmission.kernel.errors import GeometryError
from stlmission.maths.dynamics import DEFAULT_RATE_HZ
from stlmission.model.endurance import Airborne, fleet_airborne
from stlmission.model.plan import FineSamples, Plan, fine_samples
from stlmission.model.verdict import compared, is_satisfied, is_within_margin
from stlmission.report.checks import (
    _dynamics_checks,
    _obstacles,
    _separation,
    _structure,
    _within,
    _workspace,
    structure_mesh_of,
)
from stlmission.report.clauses import evaluate_clauses
from stlmission.report.durations import _durations
from stlmission.report.results import (
    Checks,
    ClauseResult,
    DistanceCheck,
    DynamicsCheck,
    Report,
    _finite_or_none,
)

if TYPE_CHECKING:
    import trimesh


def _reason(
    robustness: float,
    threshold: float,
    clauses: Sequence[ClauseResult],
    checks: Checks,
    coverage: Sequence[TaskCoverage] = (),
) -> str | None:
    problems: list[str] = []
    failing = [c for c in clauses if not c.within_margin]
    failing.sort(key=lambda c: -math.inf if c.robustness is None else c.robustness)
    for c in failing:
        who = ", ".join(c.drones) or c.drone or "-"
        rho = "-inf" if c.robustness is None else f"{c.robustness:.4g}"
        hidden = c.sampled_robustness is not None and c.sampled_robustness >= threshold
        where = (
            f"between samples ({c.sampled_robustness:.4g} at the samples)"
            if hidden
            else f"at t = {c.worst_time_s:.2f} s"
        )
        text = f"clause {c.name} ({c.kind}, {who}) robustness {rho} < ζ {threshold:g}"
        measured = [a.text() for a in checks.endurance if a.drone == c.drone]
        if c.kind == "endurance" and measured:
            problems.append(f"{text} {where}: {measured[0]}")
        else:
            problems.append(f"{text} {where}")
    if not problems and robustness < threshold:
        problems.append(compared(robustness, threshold))
    for dyn in checks.dynamics:
        if not dyn.passed:
            problems.append(_dynamics_reason(dyn))
    named = {c.drone for c in failing if c.kind == "endurance"}
    problems += [a.text() for a in checks.endurance if not a.passed and a.drone not in named]
    for dist in checks.distances:
        if not dist.passed and dist.min_m is not None:
            who = "–".join(dist.drones)
            against = f" to {dist.against}" if dist.against else ""
            problems.append(
                f"{dist.name} {who}{against} {dist.min_m:.4g} m < {dist.required_m:g} m "
                f"at t = {dist.time_s:.2f} s"
            )
    for cov in coverage:
        if not cov.passed:
            problems.append(
                f"coverage {cov.task} ({cov.drone}) {100 * cov.covered_fraction:.1f} % < "
                f"{100 * cov.required_fraction:g} % of its surface at GSD <= "
                f"{cov.required_gsd_mm:g} mm"
            )
    if not problems:
        return None
    # A broken endurance is named whatever comes first: the battery is the limit a
    # user cannot trade against a margin.
    shown = [problems[0]] + [p for p in problems[1:] if "endurance" in p]
    more = f" (and {len(problems) - len(shown)} more)" if len(problems) > len(shown) else ""
    return "; ".join(shown) + more


def _dynamics_reason(dyn: DynamicsCheck) -> str:
    axes = "xyz"
    for j in range(3):
        peak = max(dyn.peak_velocity_mps[j], dyn.exact_peak_velocity_mps[j])
        if not _within(peak, dyn.max_velocity_mps[j]):
            return (
                f"velocity {dyn.drone} |v_{axes[j]}| {peak:.4g} m/s > "
                f"{dyn.max_velocity_mps[j]:g} m/s at t = {dyn.peak_velocity_time_s[j]:.2f} s"
            )
    for j in range(3):
        peak = max(dyn.peak_acceleration_mps2[j], dyn.exact_peak_acceleration_mps2[j])
        if not _within(peak, dyn.max_acceleration_mps2[j]):
            return (
                f"acceleration {dyn.drone} |a_{axes[j]}| {peak:.4g} m/s² > "
                f"{dyn.max_acceleration_mps2[j]:g} m/s² at t = "
                f"{dyn.peak_acceleration_time_s[j]:.2f} s"
            )
    return (
        f"dynamics {dyn.drone}: waypoint velocities off the primitive's dynamics by "
        f"{dyn.continuity_residual_mps:.3g} m/s"
    )


def _endurance(plan: Plan, fine: FineSamples) -> tuple[Airborne, ...]:
    """Each drone with an ``endurance_s``: its airborne time on the fine samples (box
    membership, no STL; take-off at the mission start)."""
    positions = {d.name: fine.drones[d.name].p for d in plan.drones}
    return fleet_airborne(plan.scene.mission, fine.t, positions)


def endurance_checks(plan: Plan, rate_hz: float = DEFAULT_RATE_HZ) -> tuple[Airborne, ...]:
    """:func:`_endurance` on the plan's fine re-sampling at ``rate_hz`` (``validate``)."""
    return _endurance(plan, fine_samples(plan, rate_hz))


def make_report(
    plan: Plan,
    *,
    rate_hz: float = DEFAULT_RATE_HZ,
    mesh: trimesh.Trimesh | None = None,
    mesh_path: str | Path | None = None,
    check_structure: bool = True,
    source: str = "plan",
) -> Report:
    """Re-check ``plan`` independently (see the module docstring for every rule).

    Parameters
    ----------
    plan : Plan
        The plan to verify.
    rate_hz : float
        Fine re-sampling rate of the independent checks.
    mesh : trimesh.Trimesh, optional
        The structure mesh in world coordinates (metres); by default it is rebuilt from
        the plan's scene, or loaded from ``mesh_path``.
    mesh_path : path, optional
        A mesh file (metres, world frame) to check clearance against.
    source : str
        The plan's file name, for error messages.
    check_structure : bool
        Measure the clearance to the structure mesh at all. When the mesh cannot be
        obtained (a mesh mission's file is not found) the report fails: a certificate
        without the clearance check would not be one.

    Raises
    ------
    SpecError
        The plan's formula cannot be evaluated on its trajectories.
    GeometryError
        ``mesh_path`` does not load, or the scene's mesh file is not found or changed.
    """
    clock = time.perf_counter
    t0 = clock()
    evaluation, notes = evaluate_clauses(plan, source)
    t1 = clock()
    fine = fine_samples(plan, rate_hz)
    dynamics = _dynamics_checks(plan, fine)
    separation = _separation(plan, fine)
    obstacles = _obstacles(plan, fine)
    workspace = _workspace(plan, fine)
    t2 = clock()
    structure: DistanceCheck | None = None
    if check_structure:
        if mesh is None:
            try:
                mesh = structure_mesh_of(plan, mesh_path)
            except GeometryError as exc:
                if mesh_path is not None:
                    raise
                # No certificate without the clearance check: say what is missing.
                raise GeometryError(
                    f"{exc}; the structure clearance cannot be checked without it: run from "
                    "the mission's folder or give the mesh with --mesh"
                ) from None
        if mesh is not None:
            structure = _structure(plan, fine, mesh)
    t3 = clock()
    checks = Checks(
        rate_hz,
        len(fine.t),
        dynamics,
        separation,
        obstacles,
        structure,
        workspace,
        _endurance(plan, fine),
    )
    durations = _durations(plan, fine)
    try:
        coverage = plan_coverage(plan) if plan.photos else ()
    except GeometryError as exc:
        raise GeometryError(
            f"{exc}; the photos' coverage cannot be measured without it: run from the "
            "mission's folder (the mesh path is relative to it)"
        ) from None
    t4 = clock()
    rho = evaluation.robustness
    held = checks.passed and all(c.passed for c in coverage)
    within = is_within_margin(rho, plan.threshold) and held
    reason = None if within else _reason(rho, plan.threshold, evaluation.clauses, checks, coverage)
    return Report(
        mission=plan.scene.mission.name,
        formula=plan.formula,
        sample_period_s=plan.sample_period_s,
        threshold=plan.threshold,
        robustness=_finite_or_none(rho),
        satisfied=is_satisfied(rho) and held,
        within_margin=within,
        reason=reason,
        clauses=evaluation.clauses,
        checks=checks,
        durations=durations,
        solver=plan.solver.to_dict(),
        plan_claim={
            "robustness": plan.robustness,
            "satisfied": plan.satisfied,
            "within_margin": plan.within_margin,
            "reason": plan.reason,
            "mode": plan.mode,
        },
        notes=tuple(notes),
        sampled_robustness=_finite_or_none(evaluation.sampled_robustness),
        timings={
            "robustness_s": t1 - t0,
            "checks_s": t2 - t1,
            "structure_s": t3 - t2,
            **({"coverage_s": t4 - t3} if coverage else {}),
            "total_s": clock() - t0,
        },
        coverage=coverage,
    )


# --------------------------------------------------------------------------- text output
