"""The settings of a replan, shared by its solvers (whole, local, shifted) and its policy."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class ReplanSettings:
    """Settings of a replan.

    Parameters
    ----------
    max_iterations
        IPOPT iteration limit per refinement round.
    tolerance
        IPOPT's convergence tolerance (looser than a full solve: speed matters).
    max_rounds
        Refinement rounds that add back pruned obstacle/separation terms. One by
        default: on the NREL scenarios a second round (re-selected obstacle faces)
        changed the certified robustness by less than 1e-4 m and cost a third of the
        replan; the exact certificate decides, and a replan below ζ is retried with
        two more rounds (:mod:`stlmission.replanning.policy`).
    prune_fraction
        Obstacle and separation terms farther than this fraction of the workspace
        diagonal (at least two separations) from the initial guess are left out of the
        first round (a full solve keeps a tenth): the NLP is smaller and builds faster,
        and terms that turn out active are added back in the next round.
    """

    max_iterations: int = 300
    tolerance: float = 1e-4
    max_rounds: int = 1
    prune_fraction: float = 0.04

    def __post_init__(self) -> None:
        if self.max_iterations < 1:
            raise ValueError("Expected max_iterations >= 1.")
        if not self.tolerance > 0:
            raise ValueError("Expected tolerance > 0.")
        if self.max_rounds < 1:
            raise ValueError("Expected max_rounds >= 1.")
        if not self.prune_fraction > 0:
            raise ValueError("Expected prune_fraction > 0.")
