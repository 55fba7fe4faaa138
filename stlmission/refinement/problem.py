"""The refinement problem and its settings (no CasADi here)."""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from stlmission.maths.dynamics import Waypoints
from stlmission.model.labels import TaskWindow
from stlmission.model.mission import Mission
from stlmission.model.scene import Scene

Progress = Callable[[str], None]


@dataclass(frozen=True)
class RefineSettings:
    """Settings of the refinement NLP.

    Parameters
    ----------
    max_iterations
        IPOPT iteration limit per round.
    smoothing
        Sharpness k (1/m) of the sound smooth robustness used for the parts of user
        clauses that are not conjunctions or □.
    regularisation
        Weight μ of the normalised acceleration effort against robustness (metres).
    prune_distance_m
        Obstacle terms whose initial-guess value exceeds this are left out of the first
        round (``None``: :func:`~stlmission.refinement.default_prune_distance`, a
        twentieth of the workspace diagonal, at least three separations); separation
        terms beyond the smaller of this and two separations
        (:func:`~stlmission.refinement.safety.separation_prune_distance`).
    max_rounds
        Solve rounds that add back pruned terms found active.
    hessian
        ``"exact"`` or ``"limited-memory"`` (IPOPT's L-BFGS).
    tolerance
        IPOPT's convergence tolerance.
    check_rate_hz
        Obstacle and separation terms live on a grid at least this fine (the report
        re-checks at 100 Hz): the formula is defined on the samples, but two drones or a
        drone and a box can come closer *between* samples. After each solve the whole
        fine grid is checked and the terms found too close are added.
    clause_margins_m
        Extra margins δ_c (m) by clause name (task, home, endurance and user clauses):
        the NLP maximises r subject to ρ_c >= r + δ_c, so with δ_c the robustness clause
        c loses in flight, r is the robustness the flown plan is predicted to keep
        (``run`` with a mission ``flight`` section). The certificate is unchanged.
    time_limit_s
        Wall-clock budget of the whole refinement (``None``: none). When it runs out,
        IPOPT stops at its current iterate (``max_wall_time``) and no further round
        starts; the plan is that iterate, certified as usual and marked not satisfied.
    """

    max_iterations: int = 500
    smoothing: float = 10.0
    regularisation: float = 1e-3
    prune_distance_m: float | None = None
    max_rounds: int = 4
    hessian: str = "exact"
    tolerance: float = 1e-6
    check_rate_hz: float = 100.0
    time_limit_s: float | None = None
    clause_margins_m: tuple[tuple[str, float], ...] = ()

    def __post_init__(self) -> None:
        if not all(math.isfinite(m) and m >= 0 for _, m in self.clause_margins_m):
            raise ValueError("Expected clause_margins_m >= 0.")
        if self.time_limit_s is not None and not (0 < self.time_limit_s < math.inf):
            raise ValueError("Expected time_limit_s > 0.")
        if self.max_iterations < 1:
            raise ValueError("Expected max_iterations >= 1.")
        if not self.smoothing > 0:
            raise ValueError("Expected smoothing > 0.")
        if not self.regularisation >= 0:
            raise ValueError("Expected regularisation >= 0.")
        if self.prune_distance_m is not None and not self.prune_distance_m > 0:
            raise ValueError("Expected prune_distance_m > 0.")
        if self.max_rounds < 1:
            raise ValueError("Expected max_rounds >= 1.")
        if self.hessian not in ("exact", "limited-memory"):
            raise ValueError("Expected hessian 'exact' or 'limited-memory'.")
        if not self.tolerance > 0:
            raise ValueError("Expected tolerance > 0.")
        if not self.check_rate_hz > 0:
            raise ValueError("Expected check_rate_hz > 0.")

    @classmethod
    def from_mission(cls, mission: Mission, **overrides: Any) -> RefineSettings:
        """The settings a refine of ``mission`` uses: its ``solver`` section's iteration
        limit and smoothing, then ``overrides`` (field names of this class) on top. The
        one default of every refine (library, stages, command line, replanning)."""
        solver = mission.solver
        values = {"max_iterations": solver.max_iterations, "smoothing": solver.smoothing}
        return cls(**{**values, **overrides})


@dataclass(frozen=True)
class StartState:
    """Where a drone is when the plan starts (home at rest for a new mission)."""

    position_m: tuple[float, float, float]
    velocity_mps: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RefineProblem:
    """What refinement needs: the scene, the fixed task windows and the initial guess.

    ``home_from_s`` maps each drone to the time from which it rests at home (its planned
    return); ``start_time_s`` and ``start`` allow planning from any state (replanning).
    ``hold_until_s`` maps a drone to the time until which it must hover where it
    starts (a delayed drone): its waypoints up to then are fixed there at rest, so its
    start velocity must be zero. ``tails`` maps a drone to the part of its trajectory
    that is kept: its waypoints from the tail's start time on are fixed to the tail's
    (a replan keeps a drone at rest at home after its return, or on its old
    trajectory; IPOPT leaves fixed variables out).

    ``fixed`` maps drones of the scene's fleet that are *not* optimised to their
    trajectories (a local replan's kept drones): the NLP's separation terms keep the
    optimised drones away from them, and the certificate includes them with their
    windows and ``home_from_s`` return; they need no guess. Every fleet drone is either
    in ``guesses`` or in ``fixed``.
    """

    scene: Scene
    windows: tuple[TaskWindow, ...]
    guesses: Mapping[str, Waypoints]
    home_from_s: Mapping[str, float]
    start_time_s: float = 0.0
    start: Mapping[str, StartState] = field(default_factory=dict)
    hold_until_s: Mapping[str, float] = field(default_factory=dict)
    tails: Mapping[str, Waypoints] = field(default_factory=dict)
    fixed: Mapping[str, Waypoints] = field(default_factory=dict)

    def __post_init__(self) -> None:
        both = set(self.guesses) & set(self.fixed)
        if both:
            raise ValueError(f"Expected a drone in guesses or fixed, not both: {sorted(both)}.")
        if not self.guesses:
            raise ValueError("Expected at least one drone to optimise (guesses).")
        first = next(iter(self.guesses.values()))
        for name, w in self.fixed.items():
            if w.segments != first.segments or w.segment_time_s != first.segment_time_s:
                raise ValueError(f"Expected fixed trajectory {name!r} on the guesses' grid.")
            if abs(w.start_time_s - first.start_time_s) > 1e-9:
                raise ValueError(f"Expected fixed trajectory {name!r} to start with the guesses.")
        for name, w in self.tails.items():
            offset = (w.start_time_s - first.start_time_s) / first.segment_time_s
            if w.segment_time_s != first.segment_time_s or abs(offset - round(offset)) > 1e-9:
                raise ValueError(f"Expected tail {name!r} on the guesses' grid.")
            if w.end_time_s < first.end_time_s - 1e-9 or offset < 1 - 1e-9:
                raise ValueError(f"Expected tail {name!r} after the guesses' start, to their end.")
