r"""One vocabulary for every verdict: plan, report, replan, simulate, fly (DESIGN §13).

With :math:`\rho` the robustness of a formula (metres) and :math:`\zeta` the mission's
``robustness_threshold``:

* **satisfied**: :math:`\rho \ge 0`, the trajectory meets every clause;
* **within margin**: :math:`\rho \ge \zeta`, it meets them with the margin the user asked
  for.

A command exits 0 only within margin (the requirement the user set); otherwise 4, with the
failing clause named. Both words are written in the artefacts (``satisfied``,
``within_margin``) and in the text output, in these senses only.
"""

from __future__ import annotations

SATISFIED_AND_WITHIN = "satisfied and within margin"
SATISFIED_NOT_WITHIN = "satisfied but not within margin"
NOT_SATISFIED = "NOT satisfied"


def is_satisfied(robustness: float) -> bool:
    """:math:`\\rho \\ge 0` (``nan`` is neither satisfied nor within margin)."""
    return bool(robustness >= 0.0)


def is_within_margin(robustness: float, threshold: float) -> bool:
    """:math:`\\rho \\ge \\zeta`."""
    return bool(robustness >= threshold)


def verdict(satisfied: bool, within_margin: bool) -> str:
    """The verdict in words: 'satisfied and within margin', 'satisfied but not within
    margin' or 'NOT satisfied'."""
    if within_margin and satisfied:
        return SATISFIED_AND_WITHIN
    return SATISFIED_NOT_WITHIN if satisfied else NOT_SATISFIED


def verdict_of(robustness: float, threshold: float) -> str:
    """:func:`verdict` of a robustness against ζ."""
    return verdict(is_satisfied(robustness), is_within_margin(robustness, threshold))


def compared(robustness: float, threshold: float) -> str:
    """``robustness 0.034 < ζ 0.05``."""
    sign = ">=" if robustness >= threshold else "<"
    return f"robustness {robustness:.4g} {sign} ζ {threshold:g}"
