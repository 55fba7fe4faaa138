"""The NLP compiles its task and home rows from the fixed spec's clauses: at any
trajectory they are the exact robustness of those clauses' predicates."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np
import pytest

from stlmission.maths.dynamics import Waypoints, velocities_from_positions
from stlmission.model.labels import ClauseKind, TaskWindow
from stlmission.refinement import RefineProblem, RefineSettings, refine
from stlmission.refinement.nlp import _FixedNLP
from stlmission.spec import evaluate_clauses, trace_of
from tests.toy import resting, toy_scene


def _flight(n: int, wobble: float) -> Waypoints:
    """Drone a home -> t1 by 8 s, there (with a wobble) until 11 s, home by 19 s."""
    home, target = np.array((-3.0, -3.0, 0.5)), np.array((0.0, -1.4, 1.5))
    t = np.arange(n + 1, dtype=float)
    s = np.where(t <= 11.0, np.clip(t / 8.0, 0, 1), 1.0 - np.clip((t - 11.0) / 8.0, 0, 1))
    p = home + s[:, None] * (target - home) + wobble * np.sin(t)[:, None] * (1.0, -0.5, 0.3)
    return Waypoints(1.0, 0.0, p, velocities_from_positions(p, np.zeros(3), 1.0))


@pytest.fixture(scope="module")
def problem() -> RefineProblem:
    scene = toy_scene()
    scene = dataclasses.replace(scene, pylons=scene.pylons[:1])
    n = round(scene.mission.horizon_s)
    windows = (TaskWindow(scene.pylons[0].name, "pylon", "a", 8.0, 11.0),)
    b_home = scene.mission.drone("b").home_m
    guesses = {"a": _flight(n, 0.0), "b": resting(b_home, n)}
    return RefineProblem(scene, windows, guesses, {"a": 22.0, "b": 0.0})


def _rows_at(nlp: _FixedNLP, rows: range, trajectories: Mapping[str, Waypoints]) -> np.ndarray:
    """The clause's rows at ``trajectories`` with r = 0, i.e. its predicates' margins."""
    ca = nlp.ca
    g = ca.Function("g", [nlp.model.x], [ca.vertcat(*nlp.model._g[rows.start : rows.stop])])
    nlp.set_initial(trajectories, 0.0)
    return np.asarray(g(nlp.x0), dtype=float).ravel()


def test_pylon_and_home_rows_equal_the_exact_robustness(problem: RefineProblem) -> None:
    nlp = _FixedNLP(problem, RefineSettings(), None)
    pylon = problem.windows[0].task
    kinds = {c.name: c.kind for c in nlp.fixed.clauses}
    assert kinds[pylon] is ClauseKind.PYLON
    assert sum(kinds[name] is ClauseKind.HOME for name in nlp.clause_rows) == 2
    # □ over a box on a window: one vectorised block per axis and side.
    assert len(nlp.clause_rows[pylon]) == 6
    plan = refine(problem)
    solution = {d.name: d.waypoints for d in plan.drones}
    wobbly = {**problem.guesses, "a": _flight(round(problem.scene.mission.horizon_s), 0.3)}
    dt = problem.scene.mission.solver.sample_period_s
    for trajectories in (problem.guesses, wobbly, solution):
        exact = {
            v.clause.name: v.robustness
            for v in evaluate_clauses(nlp.fixed, trace_of(dict(trajectories), dt))
        }
        for name, rows in nlp.clause_rows.items():
            assert float(np.min(_rows_at(nlp, rows, trajectories))) == pytest.approx(
                exact[name], abs=1e-9
            ), name
