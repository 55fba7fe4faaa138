"""Weighted STL: sign preservation, reduction to classic STL, influence of weights."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from stl_strategies import DT, eval_formulas, eval_traces

from stlmission.maths.stl import (
    Always,
    And,
    Eventually,
    Formula,
    Or,
    Trace,
    horizon_samples,
    parse,
    robustness,
    robustness_signal,
    strip_weights,
)

A = parse("x(d1) >= 0")
B = parse("y(d1) >= 0")


def point(x: float, y: float, n: int = 1) -> Trace:
    return Trace(1.0, {"d1": np.tile([x, y, 0.0], (n, 1))})


@settings(max_examples=200, deadline=None)
@given(eval_formulas(depth=4, weighted=True), eval_traces(min_size=14, max_size=24))
def test_weights_preserve_the_sign_of_robustness(formula: Formula, trace: Trace) -> None:
    if horizon_samples(formula, DT) > trace.n_samples - 1:
        return
    weighted = robustness_signal(formula, trace)
    classic = robustness_signal(strip_weights(formula), trace)
    np.testing.assert_array_equal(np.sign(weighted), np.sign(classic))


@pytest.mark.parametrize(
    ("weighted", "classic"),
    [
        ("&{3, 3}(x(d1) >= 0, y(d1) >= 0)", "x(d1) >= 0 & y(d1) >= 0"),
        (
            "|{0.5, 0.5, 0.5}(x(d1) >= 1, y(d1) >= 0, x(d1) <= -1)",
            "x(d1) >= 1 | y(d1) >= 0 | x(d1) <= -1",
        ),
        ("G[0, 3]{2, 2} x(d1) >= 0", "G[0, 3] x(d1) >= 0"),
        ("F[1, 3]{7} y(d1) <= 0", "F[1, 3] y(d1) <= 0"),
    ],
)
def test_equal_weights_give_exactly_classic_robustness(weighted: str, classic: str) -> None:
    rng = np.random.default_rng(0)
    trace = Trace(1.0, {"d1": rng.normal(size=(12, 3))})
    np.testing.assert_array_equal(
        robustness_signal(parse(weighted), trace), robustness_signal(parse(classic), trace)
    )


def test_heavier_conjunct_decides_when_both_hold() -> None:
    tr = point(1.0, 2.0)  # ρA = 1, ρB = 2: classic min picks A
    assert robustness(And((A, B)), tr) == 1.0
    # weights (1, 4): normalised 0.4, 1.6; satisfied operands are divided by them
    assert robustness(And((A, B), (1.0, 4.0)), tr) == pytest.approx(2.0 / 1.6)
    assert robustness(And((A, B), (4.0, 1.0)), tr) == pytest.approx(1.0 / 1.6)


def test_heavier_conjunct_weighs_more_when_violated() -> None:
    tr = point(-1.0, -1.0)
    light = robustness(And((A, B), (1.0, 4.0)), point(-1.0, 5.0))
    heavy = robustness(And((A, B), (4.0, 1.0)), point(-1.0, 5.0))
    assert heavy < light < 0  # violating the important operand costs more
    assert robustness(And((A, B), (1.0, 4.0)), tr) == pytest.approx(-1.6)


def test_heavier_disjunct_decides() -> None:
    tr = point(-1.0, -2.0)  # classic max picks A (−1)
    assert robustness(Or((A, B)), tr) == -1.0
    # violated operands are divided by their normalised weight in a disjunction
    assert robustness(Or((A, B), (1.0, 4.0)), tr) == pytest.approx(-2.0 / 1.6)
    tr = point(1.0, 2.0)
    assert robustness(Or((A, B), (4.0, 1.0)), tr) == pytest.approx(1.6)


def test_time_weights_split_the_window_into_groups() -> None:
    # G[0,2] at dt = 1 covers 3 samples: groups ⌊i·2/3⌋ = 0, 0, 1; weights (1, 4) per
    # sample (1, 1, 4), mean 2, normalised (0.5, 0.5, 2).
    xs = np.array([[3.0, 0, 0], [2.0, 0, 0], [1.0, 0, 0]])
    tr = Trace(1.0, {"d1": xs})
    classic = robustness(Always((0, 2), A), tr)
    assert classic == 1.0
    assert robustness(Always((0, 2), A, (1.0, 4.0)), tr) == pytest.approx(min(6.0, 4.0, 0.5))
    assert robustness(Eventually((0, 2), A, (1.0, 4.0)), tr) == pytest.approx(max(1.5, 1.0, 2.0))
    assert robustness(Always((0, 2), A, (4.0, 1.0)), tr) == pytest.approx(
        # per sample (4, 4, 1), mean 3: normalised (4/3, 4/3, 1/3)
        min(3.0 / (4 / 3), 2.0 / (4 / 3), 1.0 / (1 / 3))
    )


def test_weights_round_trip_through_text() -> None:
    f = Always((0, 10), And((A, B), (2.0, 0.5)), (1.0, 3.0))
    assert str(f) == "G[0, 10]{1, 3} &{2, 0.5}(x(d1) >= 0, y(d1) >= 0)"
    assert parse(str(f)) == f
    assert strip_weights(f) == parse("G[0, 10] (x(d1) >= 0 & y(d1) >= 0)")
