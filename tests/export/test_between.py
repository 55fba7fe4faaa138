"""The export certificate between samples: the consumer's polynomial pieces on an aligned
grid, certified by the continuous bound; a file that is right at every sample but wrong
between them is caught."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import pytest

import stlmission.export.writer as writer
from stlmission.export import export_plan
from stlmission.export.between import Pieces, aligned_period
from stlmission.export.offboard import hermite_pieces
from stlmission.export.polynomial import PiecewisePolynomial
from stlmission.report import evaluate_clauses


def test_cells_are_the_pieces_on_the_grid() -> None:
    rng = np.random.default_rng(3)
    pieces = Pieces(np.array([1.0, 2.5]), np.array([1.5, 1.0]), rng.normal(size=(2, 3, 6)))
    period = aligned_period([pieces], 0.5, 1.0)
    assert period == pytest.approx(0.5)  # boundaries 1, 2.5, 3.5 from 0.5: halves
    cells = pieces.cells(0.0, 0.5, 9)  # from 0 (before the first piece: held)
    for i in range(9):
        for u in (0.0, 0.3, 0.9):  # (random pieces jump at their boundaries)
            value = np.polynomial.polynomial.polyval(u, cells[i].T)  # (3,)
            expected, _ = pieces.at(np.array([0.5 * (i + u)]))
            assert np.allclose(value, expected[0], atol=1e-12)
    assert aligned_period([pieces], 0.0, np.sqrt(2.0)) is None


def test_hermite_pieces_match_the_rows() -> None:
    t = np.array([0.0, 0.4, 1.0])
    p = np.array([[0.0, 1.0, 2.0], [1.0, 0.0, 2.5], [3.0, 1.0, 2.0]])
    v = np.array([[0.0, 0.0, 0.0], [2.0, -1.0, 0.5], [1.0, 1.0, 0.0]])
    a = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, -1.0]])
    pieces = hermite_pieces(t, p, v, a)
    got_p, got_v = pieces.at(t)
    assert np.allclose(got_p, p) and np.allclose(got_v, v)
    c = pieces.coefficients  # acceleration at both ends of each piece
    h = pieces.durations
    acc0 = 2 * c[:, :, 2]
    acc1 = sum(j * (j - 1) * c[:, :, j] * h[:, None] ** (j - 2) for j in range(2, 6))
    assert np.allclose(acc0, a[:-1]) and np.allclose(acc1, a[1:])


@pytest.mark.parametrize("fmt", ["poly", "px4", "csv"])
def test_time_exact_exports_are_certified_between_samples(
    mockup_planned: Any, tmp_path: Path, fmt: str
) -> None:
    _, _, plan = mockup_planned
    report = export_plan(plan, fmt, tmp_path).report
    assert report is not None and report.between_samples
    planned, _ = evaluate_clauses(plan)
    tol = 1e-4 if fmt == "csv" else 1e-5  # csv rows have 6 decimals, px4 7
    for c, p in zip(report.clauses, planned.clauses, strict=True):
        assert c.planned_robustness == p.robustness  # the plan's certificate between samples
        assert c.exported_robustness == pytest.approx(p.robustness, abs=tol), c.name
        assert c.exported_sampled_robustness == pytest.approx(p.sampled_robustness, abs=tol)
    # the samples hide something here: the certificate between them is lower
    assert any(c.exported_robustness < c.exported_sampled_robustness - 1e-3 for c in report.clauses)
    assert report.exported_robustness == pytest.approx(planned.robustness, abs=tol)


def test_waypoint_missions_stay_at_the_samples(mockup_planned: Any, tmp_path: Path) -> None:
    from stlmission.export import GeodeticOrigin

    _, _, plan = mockup_planned
    report = export_plan(plan, "qgc", tmp_path, origin=GeodeticOrigin(47.0, 8.0, 400.0)).report
    assert report is not None and not report.between_samples
    assert all(c.exported_sampled_robustness is None for c in report.clauses)


def test_a_file_wrong_only_between_samples_exits_4(
    mockup_planned: Any, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """uav1's polynomial gets a 3 m bump in x on one piece that vanishes at the piece's
    ends and middle (the plan's samples, every 0.5 s): at the samples the file is the
    plan, between them it leaves the workspace or hits the tower."""
    _, _, plan = mockup_planned
    real = writer.plan_polynomial

    def bumped(plan_: Any, drone: str, frame: Any) -> PiecewisePolynomial:
        poly = real(plan_, drone, frame)
        if drone != "uav1":
            return poly
        c = poly.coefficients.copy()
        k, T = 40, float(poly.durations[40])
        bump = np.polynomial.polynomial.polyfromroots([0.0, T / 2, T]) * (3.0 / 0.0481125)
        c[k, 0, : len(bump)] += bump  # peak |bump| ~ 3 m between samples
        return PiecewisePolynomial(poly.durations, c)

    monkeypatch.setattr(writer, "plan_polynomial", bumped)
    report = export_plan(plan, "poly", tmp_path).report
    assert report is not None and report.between_samples
    hidden = [
        c for c in report.clauses
        if c.exported_sampled_robustness is not None
        and c.exported_sampled_robustness >= plan.threshold and not c.satisfied
    ]  # fmt: skip
    assert hidden, [
        (c.name, c.exported_sampled_robustness, c.exported_robustness) for c in report.clauses
    ]
    assert not report.within_margin
