"""Row groups (issue #16): a rebuild of refine's solver differentiates only the rows
added since the previous build, and its derivatives, bounds and parameters are those of
the whole NLP built from scratch."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

from stlmission.allocation import allocate
from stlmission.geometry import extract_scene
from stlmission.refinement import RefineProblem, RefineSettings, problem_from_allocation
from stlmission.refinement.nlp import _FixedNLP
from stlmission.refinement.safety import _active_terms, default_prune_distance
from tests.geometry.support import mission

ca = pytest.importorskip("casadi")


@pytest.fixture(scope="module")
def problem() -> RefineProblem:
    # Scans (tube rows), two drones (separation rows) and obstacles (face rows).
    return problem_from_allocation(allocate(extract_scene(mission("mockup_2uav"))))


def _terms(nlp: _FixedNLP, problem: RefineProblem, scale: float) -> tuple[set[Any], set[Any]]:
    """Obstacle and separation terms within ``scale`` prune distances of the guess."""
    coarse = nlp.sample_positions(dict(problem.guesses))
    distance = scale * default_prune_distance(problem.scene)
    return _active_terms(coarse, problem.scene, nlp.separations, distance, nlp.fine_ratio)


def _first_round(problem: RefineProblem, settings: RefineSettings | None = None) -> _FixedNLP:
    """An NLP with the first round's terms (the default prune distance), solver built."""
    nlp = _FixedNLP(problem, settings or RefineSettings(), None)
    obstacle, separation = _terms(nlp, problem, 1.0)
    nlp.select_faces(obstacle, nlp.fine_positions(dict(problem.guesses)))
    nlp.add_separation_terms(separation)
    nlp.set_initial(dict(problem.guesses), 0.0)
    nlp._build()
    return nlp


def _grow(nlp: _FixedNLP, problem: RefineProblem) -> tuple[int, int]:
    """Add every obstacle and separation term within 10 prune distances that the NLP
    lacks; returns how many of each."""
    obstacle, separation = _terms(nlp, problem, 10.0)
    new_obstacle = obstacle - nlp.obstacle_terms
    nlp.select_faces(nlp.obstacle_terms | obstacle, nlp.fine_positions(dict(problem.guesses)))
    return len(new_obstacle), nlp.add_separation_terms(separation)


def _dense(value: Any) -> np.ndarray:
    return np.asarray(ca.densify(value), dtype=float)


def test_rebuild_differentiates_only_the_new_rows(
    problem: RefineProblem, monkeypatch: pytest.MonkeyPatch
) -> None:
    nlp = _first_round(problem)
    first = nlp.groups[0]
    assert nlp.builds == 1 and len(nlp.groups) == 1 and first.tubes
    rows = first.rows
    n_obstacle, n_separation = _grow(nlp, problem)
    assert n_obstacle > 0 and n_separation > 0
    jacobians: list[int] = []
    hessians: list[int] = []
    jacobian, hessian = ca.jacobian, ca.hessian

    def counting_jacobian(g: Any, x: Any) -> Any:
        jacobians.append(int(g.numel()))
        return jacobian(g, x)

    def counting_hessian(f: Any, x: Any) -> Any:
        hessians.append(int(f.numel()))
        return hessian(f, x)

    monkeypatch.setattr(ca, "jacobian", counting_jacobian)
    monkeypatch.setattr(ca, "hessian", counting_hessian)
    nlp._build()
    # One new group at the end of g: the new face rows and separation rows only, one
    # Jacobian of those rows and one Hessian (of λ_b·g_b, the separation rows).
    assert nlp.builds == 2 and len(nlp.groups) == 2 and nlp.groups[0] is first
    added = nlp.groups[1]
    assert not added.tubes and added.rows == n_obstacle + n_separation
    assert jacobians == [added.rows] and hessians == [1]
    # Nothing new: the solver is kept, nothing is differentiated.
    nlp._build()
    assert nlp.builds == 2 and jacobians == [added.rows] and len(hessians) == 1
    assert sum(g.rows for g in nlp.groups) == rows + added.rows


def test_rebuilt_derivatives_equal_casadis_of_the_whole_nlp(problem: RefineProblem) -> None:
    nlp = _first_round(problem)
    _grow(nlp, problem)
    nlp._build()
    assert len(nlp.groups) == 2
    x, p, f, g, nonlinear = nlp._expressions()
    # Every row CasADi finds nonlinear is marked so (the Hessian is over those only).
    truly = np.flatnonzero(np.array(ca.which_depends(g, x, 2, True)))
    assert truly.size and set(truly.tolist()) <= set(nonlinear.tolist())
    rng = np.random.default_rng(17)
    point = (rng.normal(size=x.numel()), rng.normal(size=p.numel()))
    lam_f, duals = 0.7, rng.normal(size=g.numel())
    ours = nlp._derivatives
    values, jacobian = ours["jac_g"](*point)
    reference = ca.Function("j", [x, p], [g, ca.jacobian(g, x)])(*point)
    np.testing.assert_array_equal(_dense(values), _dense(reference[0]))
    np.testing.assert_array_equal(_dense(jacobian), _dense(reference[1]))
    sym_f, sym_g = ca.SX.sym("lf"), ca.SX.sym("lg", g.numel())
    hessian = ca.triu(ca.hessian(sym_f * f + ca.dot(sym_g, g), x)[0])
    expected = ca.Function("h", [x, p, sym_f, sym_g], [hessian])(*point, lam_f, duals)
    got = ours["hess_lag"](*point, lam_f, duals)
    np.testing.assert_allclose(_dense(got), _dense(expected), rtol=1e-9, atol=1e-12)
    objective, gradient = ours["grad_f"](*point)
    expected_f = ca.Function("f", [x, p], [f, ca.gradient(f, x)])(*point)
    assert float(objective) == pytest.approx(float(expected_f[0]), rel=1e-12)
    np.testing.assert_allclose(_dense(gradient), _dense(expected_f[1]), rtol=1e-12)


def test_rows_bounds_and_parameters_match_a_single_build(problem: RefineProblem) -> None:
    # The grown NLP (two groups) and one built with every term before its first build
    # (one group) hold the same rows with the same bounds, in another order.
    grown = _first_round(problem)
    _grow(grown, problem)
    grown._build()
    once = _FixedNLP(problem, RefineSettings(), None)
    once.obstacle_faces.update(grown.obstacle_faces)  # the faces grown chose, in one go
    once.add_separation_terms(grown.separation_terms)
    once._build()
    assert len(once.groups) == 1

    def rows(nlp: _FixedNLP) -> np.ndarray:
        lbg, ubg, values = nlp._bounds()
        g = _dense(nlp._derivatives["jac_g"](grown.x0, values)[0]).ravel()
        assert g.size == lbg.size == ubg.size
        return np.array(sorted(zip(np.round(g, 9), lbg, ubg)))

    np.testing.assert_allclose(rows(grown), rows(once), rtol=0, atol=1e-9)


def test_warm_multipliers_of_a_rebuilt_solver_are_the_old_ones_then_zeros(
    problem: RefineProblem,
) -> None:
    nlp = _first_round(problem)
    old = np.arange(1.0, nlp.groups[0].rows + 1)
    nlp._warm = {"lam_x0": np.zeros(nlp.model.x.numel()), "lam_g0": old.copy()}
    _grow(nlp, problem)
    nlp._build()
    lam = nlp._warm["lam_g0"]
    assert lam.size == sum(g.rows for g in nlp.groups)
    np.testing.assert_array_equal(lam[: old.size], old)
    assert not lam[old.size :].any()


def test_grown_solver_with_limited_memory_hessian_solves(problem: RefineProblem) -> None:
    # L-BFGS: no group has a Hessian and the solver gets no hess_lag; a grown solver of
    # two groups still runs (a few iterations from the guess).
    settings = RefineSettings(hessian="limited-memory", max_iterations=3)
    nlp = _first_round(problem, settings)
    _grow(nlp, problem)
    _, stats, r = nlp.solve()
    assert len(nlp.groups) == 2 and all(g.hess is None for g in nlp.groups)
    assert set(nlp._derivatives) == {"grad_f", "jac_g"}
    assert 1 <= stats.iterations <= 3 and np.isfinite(r)
