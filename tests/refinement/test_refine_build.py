"""The solver's derivative functions (issue #16): the Hessian of the Lagrangian is taken
over the rows the NLP marks nonlinear only, so a row marked affine that is not would make
IPOPT's Hessian silently wrong. These tests compare against CasADi's own derivatives."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.allocation import allocate
from stlmission.geometry import extract_scene
from stlmission.refinement import RefineSettings, problem_from_allocation
from stlmission.refinement.nlp import _FixedNLP
from stlmission.refinement.safety import _active_terms, default_prune_distance
from tests.geometry.support import mission
from tests.toy import toy_mission, toy_problem, toy_scene

ca = pytest.importorskip("casadi")


def _nlp_with_safety_terms(problem) -> _FixedNLP:  # type: ignore[no-untyped-def]
    """The first round's NLP: obstacle faces and separation terms selected from the guess."""
    nlp = _FixedNLP(problem, RefineSettings(), None)
    scene = problem.scene
    coarse = nlp.sample_positions(dict(problem.guesses))
    # A prune distance as large as the scene: every pair and obstacle is a term.
    far = 10.0 * default_prune_distance(scene)
    obstacle, separation = _active_terms(coarse, scene, nlp.separations, far, nlp.fine_ratio)
    nlp.select_faces(obstacle, nlp.fine_positions(dict(problem.guesses)))
    nlp.add_separation_terms(separation)
    return nlp


def _check_derivatives(nlp: _FixedNLP) -> int:
    """Every row CasADi finds nonlinear is marked so; the solver's jac_g and hess_lag
    equal CasADi's own at a random point. Returns the number of nonlinear rows."""
    nlp._build()
    x, p, f, g, nonlinear = nlp._expressions()
    truly = np.flatnonzero(np.array(ca.which_depends(g, x, 2, True)))
    assert set(truly.tolist()) <= set(nonlinear.tolist())
    ours = nlp._derivatives
    lam_f, lam_g = ca.SX.sym("lf"), ca.SX.sym("lg", g.numel())
    hessian = ca.triu(ca.hessian(lam_f * f + ca.dot(lam_g, g), x)[0])
    reference = ca.Function("h", [x, p, lam_f, lam_g], [hessian])
    rng = np.random.default_rng(16)
    point = (rng.normal(size=x.numel()), rng.normal(size=p.numel()), 0.7)
    duals = rng.normal(size=g.numel())
    expected = np.asarray(ca.densify(reference(*point, duals)), dtype=float)
    got = np.asarray(ca.densify(ours["hess_lag"](*point, duals)), dtype=float)
    np.testing.assert_allclose(got, expected, rtol=1e-9, atol=1e-12)
    jacobian = np.asarray(ca.densify(ours["jac_g"](*point[:2])[1]), dtype=float)
    expected_j = np.asarray(ca.densify(ca.Function("j", [x, p], [ca.jacobian(g, x)])(*point[:2])))
    np.testing.assert_allclose(jacobian, expected_j, rtol=0, atol=0)
    return int(truly.size)


def test_mockup_hessian_is_over_the_nonlinear_rows() -> None:
    # Scans (tube rows), two drones (separation rows) and obstacles (affine face rows).
    problem = problem_from_allocation(allocate(extract_scene(mission("mockup_2uav"))))
    nlp = _nlp_with_safety_terms(problem)
    assert nlp.tubes and nlp.separation_terms and nlp.obstacle_faces
    assert _check_derivatives(nlp) > 0


def test_user_clause_rows_are_marked_nonlinear() -> None:
    # ◇ falls back to the sound smooth robustness: a nonlinear row of the model.
    scene = toy_scene(toy_mission(extra_clauses=("F[12,15] (z(b) >= 1.6)",)))
    nlp = _nlp_with_safety_terms(toy_problem(scene))
    assert nlp.model.nonlinear_rows().size > 0
    _check_derivatives(nlp)


def test_every_workspace_wall_is_a_row_at_every_sample() -> None:
    # Workspace walls are not pruned (with far walls left out, IPOPT's iterates left the
    # workspace within a round and refine of the IEA 15-MW yawed 75° took minutes): every
    # (drone, wall, sample) has its row r <= wall distance.
    from stlmission.refinement.safety import _workspace_terms

    problem = toy_problem()
    nlp = _FixedNLP(problem, RefineSettings(), None)
    ws = problem.scene.mission.workspace
    everything = _workspace_terms(nlp.reference, ws.lo, ws.hi, np.inf)
    assert nlp.workspace_terms == everything
    assert len(everything) == 6 * sum(len(p) for p in nlp.reference.values())
    # At r = 0 the rows are the distances.
    nlp.set_initial(dict(problem.guesses), 0.0)
    g = ca.Function("g", [nlp.model.x], [nlp.model.g])
    values = np.asarray(g(nlp.x0), dtype=float).ravel()
    for name, face, i in sorted(everything)[::37]:
        p = nlp.reference[name][i]
        distance = p[face] - ws.lo[face] if face < 3 else ws.hi[face - 3] - p[face - 3]
        assert np.any(np.abs(values - distance) < 1e-12)


def test_separation_rows_take_the_pair_and_bound_of_the_specs_clause() -> None:
    # The spec owns the separation rule: a clause asking 2.5 m instead of the mission's
    # separation_m gives rows ||p_a - p_b|| - 2.5 >= r, and no clause no term.
    import dataclasses

    from stlmission.maths.stl import Always, Dist
    from stlmission.model.labels import ClauseKind
    from stlmission.spec import fixed_spec

    problem = toy_problem()
    base = fixed_spec(problem.scene, problem.windows, problem.home_from_s)
    (clause,) = [c for c in base.clauses if c.kind is ClauseKind.SEPARATION]
    keep = clause.formula.child
    wider = Always(clause.formula.interval, Dist(keep.drone1, keep.drone2, ">=", 2.5))
    clauses = tuple(
        dataclasses.replace(c, formula=wider) if c is clause else c for c in base.clauses
    )
    nlp = _FixedNLP(problem, RefineSettings(), None, dataclasses.replace(base, clauses=clauses))
    assert nlp.separations == {frozenset((keep.drone1, keep.drone2)): 2.5}
    a, b = nlp.names
    assert nlp.add_separation_terms({(a, b, 3)}) == 1
    nlp.set_initial(dict(problem.guesses), 0.0)
    row = ca.Function("row", [nlp.model.x], [nlp.model._g[-1]])(nlp.x0)
    fine = nlp.fine_positions(dict(problem.guesses))
    assert float(row) == pytest.approx(np.linalg.norm(fine[a][3] - fine[b][3]) - 2.5, abs=1e-6)
    coarse = nlp.sample_positions(dict(problem.guesses))
    assert _active_terms(coarse, problem.scene, {}, np.inf)[1] == set()
    assert _active_terms(coarse, problem.scene, nlp.separations, np.inf)[1]


def test_the_solver_builds_are_recorded_only_inside_an_observer_block() -> None:
    # The record a benchmark reads NLP sizes from, checked against CasADi's own
    # Jacobian of the rows and the model's sizes.
    from stlmission.refinement.ipopt import observe_solver_builds

    nlp = _FixedNLP(toy_problem(), RefineSettings(), None)
    with observe_solver_builds() as builds:
        nlp._build()
    x, g = nlp.model.x, nlp.model.g
    (build,) = builds
    assert (build.variables, build.rows) == (x.numel(), g.numel())
    assert build.jac_nnz == ca.jacobian(g, x).nnz()
    assert build.hess_nnz is not None and 0 < build.hess_nnz <= x.numel() * (x.numel() + 1) // 2
    a, b = nlp.names
    nlp.add_separation_terms({(a, b, 0)})
    nlp._build()
    assert nlp.builds == 2 and len(builds) == 1
