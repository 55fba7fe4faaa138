"""refine's active-set rounds (#16): terms outside the first selection that the solution
brings below r always get a round of their own, and a round for re-selected obstacle
faces is solved only when a changed face's row was tight at the solution."""

from __future__ import annotations

from typing import Any

import numpy as np
import pytest

import stlmission.refinement as refinement
from stlmission.refinement import refine
from stlmission.refinement.nlp import _FixedNLP
from stlmission.refinement.safety import _active_terms, _tight_face_changes
from stlmission.spec import build_spec
from tests.toy import toy_problem, toy_scene

pytest.importorskip("casadi")


class _Rounds:
    """Records, per solved round, the NLP's terms and what refine decided from them."""

    def __init__(self, monkeypatch: pytest.MonkeyPatch, tight: Any = None) -> None:
        self.solves: list[tuple[int, int, float]] = []
        self.missing: list[int] = []
        self.changed: list[int] = []
        self.tight: list[int] = []
        rounds = self
        solve, select = _FixedNLP.solve, _FixedNLP.select_faces
        missing_terms = refinement._missing_terms
        tight_changes = tight or refinement._tight_face_changes

        def solve_(nlp: _FixedNLP) -> Any:
            out = solve(nlp)
            rounds.solves.append((len(nlp.obstacle_faces), len(nlp.separation_terms), out[2]))
            return out

        def select_(nlp: _FixedNLP, terms: Any, reference: Any) -> int:
            changed = select(nlp, terms, reference)
            if rounds.solves:  # not the initial selection
                rounds.changed.append(changed)
            return changed

        def missing_(*args: Any) -> Any:
            obstacle, separation = missing_terms(*args)
            rounds.missing.append(len(obstacle) + len(separation))
            return obstacle, separation

        def tight_(*args: Any) -> int:
            count = int(tight_changes(*args))
            rounds.tight.append(count)
            return count

        monkeypatch.setattr(_FixedNLP, "solve", solve_)
        monkeypatch.setattr(_FixedNLP, "select_faces", select_)
        monkeypatch.setattr(refinement, "_missing_terms", missing_)
        monkeypatch.setattr(refinement, "_tight_face_changes", tight_)


def _clearance_below_r(plan: Any, r: float) -> int:
    """Obstacle and separation terms of ``plan`` on a 100 Hz grid below 0.9 r."""
    scene = plan.scene
    fine = {d.name: d.waypoints.sample(0.01).p for d in plan.drones}
    separations = build_spec(scene).separations()
    obstacle, separation = _active_terms(fine, scene, separations, 0.9 * r)
    return len(obstacle) + len(separation)


def test_terms_the_first_selection_missed_get_a_round_even_with_no_tight_face(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """The toy's guess rests at home, further from the tower than the prune distance, so
    round 1 has no obstacle term and its solution crosses the tower: with no face ever
    reported tight, the missing terms alone still force the second round."""
    rounds = _Rounds(monkeypatch, tight=lambda *args: 0)
    plan = refine(toy_problem())
    assert rounds.solves[0][0] == 0  # nothing selected from the guess
    assert rounds.missing[0] > 0
    assert len(rounds.solves) >= 2 and sum(rounds.solves[1][:2]) >= rounds.missing[0]
    assert rounds.missing[-1] == 0
    assert plan.passed, plan.reason
    assert plan.smooth_robustness is not None
    assert _clearance_below_r(plan, plan.smooth_robustness) == 0


def test_a_round_follows_only_missing_terms_or_a_tight_face_change(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """On mockup_2uav rounds 1 and 2 change faces of rows that held r (r rises from 0.077
    to 0.083); round 3 changes 80-odd faces, none tight, and refine stops there, where the
    rule that counted every changed face solved a fourth round (1 iteration, r unchanged).
    The camera's pointing clause of blade 3, planned after the positions, then certifies
    the plan at 0.0730."""
    from stlmission.allocation import allocate
    from stlmission.geometry import extract_scene
    from stlmission.refinement import problem_from_allocation
    from tests.geometry.support import mission

    problem = problem_from_allocation(allocate(extract_scene(mission("mockup_2uav"))))
    rounds = _Rounds(monkeypatch)
    plan = refine(problem)
    solved = len(rounds.solves)
    assert len(rounds.tight) == len(rounds.missing) == len(rounds.changed) == solved
    for k in range(solved - 1):  # every round but the last was asked for
        assert rounds.missing[k] > 0 or rounds.tight[k] > 0
    assert rounds.missing[-1] == 0 and rounds.tight[-1] == 0
    assert rounds.changed[-1] > 0  # faces did change: the old rule would have gone on
    assert solved >= 2 and rounds.solves[-1][2] > rounds.solves[0][2] + 1e-3
    assert plan.passed and plan.robustness == pytest.approx(0.07302, abs=5e-5)


def test_tight_face_changes_counts_only_changed_faces_of_tight_rows() -> None:
    scene = toy_scene()  # one tower box, x and y in [-0.4, 0.4]
    r = 0.1
    points = np.array(
        [
            [-0.5, 0.0, 2.0],  # 0.1 below the x face: tight at r = 0.1
            [-1.0, 0.0, 2.0],  # 0.6 below it: slack
            [-0.5005, 0.0, 2.0],  # within the tolerance max(1e-3, 0.01 r) of r
            [-0.502, 0.0, 2.0],  # beyond it
            [0.0, 0.5, 2.0],  # 0.1 above the y face (face 4)
        ]
    )
    fine = {"a": points, "b": points}
    before = {("a", 0, i): 0 for i in range(4)} | {("a", 0, 4): 4, ("b", 0, 0): 0}
    after = {key: 3 for key in before} | {("b", 0, 0): 0, ("a", 0, 5): 1}
    # Changed: a/0..4; tight among them: samples 0, 2 (face 0) and 4 (face 4). b/0 is
    # tight but unchanged; a/5 is a new term.
    assert _tight_face_changes(before, after, fine, scene, r) == 3
    assert _tight_face_changes(before, before, fine, scene, r) == 0
    assert _tight_face_changes(before, after, fine, scene, -1.0) == 0
