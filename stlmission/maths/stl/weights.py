r"""Weighted STL: how operand and time weights modulate robustness.

We follow the construction of Mehdipour, Vasile and Belta, "Specifying user preferences
using weighted signal temporal logic" (IEEE L-CSS, 2021): a weighted operator applies a
positive, sign-dependent factor to each operand's robustness before the min (and) or
max (or), so that an important operand weighs more in the result whatever its sign,
and the sign of robustness (hence satisfaction) never changes. Their factors are
((1/2 − p̄_i)·sign(r_i) + 1/2) with p̄ the weights normalised to sum 1; ours differ only
in the normalisation, chosen so that **equal weights give exactly the classic
robustness** (theirs give a sign-dependent multiple of it):

.. math::

    \bar w_i = w_i / \operatorname{mean}(w), \qquad
    \gamma(\omega, r) = \begin{cases} r / \omega & r > 0 \\ \omega\, r & r \le 0 \end{cases}

    \rho(\wedge^w(\varphi_1..\varphi_n)) = \min_i \gamma(\bar w_i, \rho_i), \qquad
    \rho(\vee^w(\varphi_1..\varphi_n)) = \max_i \gamma(1/\bar w_i, \rho_i).

In a conjunction a heavier operand counts as less satisfied when it holds and as more
violated when it fails, so it is more likely to be the one that decides the min; in a
disjunction it counts as more satisfied / less violated, so it is more likely to win
the max. γ is increasing with slopes ω and 1/ω, and γ(ω, r) has the sign of r, so by
induction the weighted robustness of every formula has the sign of the classic one.

Time weights on ``G[a,b]{w_1..w_m} φ`` / ``F[a,b]{...} φ`` (a simpler scheme than a
weight per sample, and independent of the sample period): the L = b_idx − a_idx + 1
window samples are split into m consecutive groups, sample i (0-based within the
window) belonging to group ⌊i·m / L⌋, and each group's samples carry its weight. Then
G is the weighted conjunction over the window samples and F the weighted disjunction,
with weights normalised by their mean over the L samples. (With L < m some groups are
empty and their weights unused.)

``U`` and ``->`` carry no weights.
"""

from __future__ import annotations

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.stl.formula import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Next,
    Not,
    Or,
    Until,
)


def normalized(weights: tuple[float, ...]) -> FloatArray:
    """Return the weights divided by their mean (equal weights -> all ones)."""
    array = np.asarray(weights, dtype=np.float64)
    result: FloatArray = array / array.mean()
    return result


def gamma(omega: float, r: FloatArray) -> FloatArray:
    """Apply the sign-dependent factor: r/ω where r > 0, ω·r elsewhere."""
    result: FloatArray = np.where(r > 0, r / omega, r * omega)
    return result


def time_groups(length: int, n_groups: int) -> list[tuple[int, int, int]]:
    """Split window samples 0..length−1 into ``n_groups`` consecutive groups.

    Returns
    -------
    list of (group index, first sample, last sample), empty groups omitted.
    """
    index = (np.arange(length) * n_groups) // length
    groups = []
    for g in range(n_groups):
        members = np.flatnonzero(index == g)
        if members.size:
            groups.append((g, int(members[0]), int(members[-1])))
    return groups


def time_weights(weights: tuple[float, ...], length: int) -> FloatArray:
    """Return the mean-normalised weight of each of the ``length`` window samples."""
    index = (np.arange(length) * len(weights)) // length
    per_sample = np.asarray(weights, dtype=np.float64)[index]
    result: FloatArray = per_sample / per_sample.mean()
    return result


def strip_weights(formula: Formula) -> Formula:
    """Return ``formula`` with every weight removed (its classic STL counterpart)."""
    if isinstance(formula, And):
        return And(tuple(strip_weights(c) for c in formula.operands))
    if isinstance(formula, Or):
        return Or(tuple(strip_weights(c) for c in formula.operands))
    if isinstance(formula, Always):
        return Always(formula.interval, strip_weights(formula.child))
    if isinstance(formula, Eventually):
        return Eventually(formula.interval, strip_weights(formula.child))
    if isinstance(formula, Not):
        return Not(strip_weights(formula.child))
    if isinstance(formula, Next):
        return Next(strip_weights(formula.child))
    if isinstance(formula, Implies):
        return Implies(strip_weights(formula.left), strip_weights(formula.right))
    if isinstance(formula, Until):
        return Until(formula.interval, strip_weights(formula.left), strip_weights(formula.right))
    return formula
