"""The typed result of ``stlmission allocate``: the body of ``allocation.json``.

Layout of the body (all times in seconds, positions in metres)::

    scene           Scene.to_dict(): the mission and extracted geometry
    objective       "makespan" | "total"
    mode            "default" | "exact"
    milp            {status, proven_optimal, objective_value, model_objective, bound,
                     gap, subtours_repaired, relocations, cuts_added,
                     solves, backend}
    routes          [{drone, visits: [{task, kind, reversed, arrive_s, start_s, end_s}],
                      legs: [{depart_s, arrive_s, flight_s, via_m, via_s}],
                      return_s, flight_time_s}]       legs[k] leads to visits[k]; the
                                                      last leg returns home
    initial_guess   [{drone, waypoints: Waypoints.to_dict()}]
    makespan_s      latest return_s
    stretch_factor  >= 1, factor applied to the flight times for the initial guess
    notes           [str]
    timings         {graph_s, milp_s, guess_s, total_s}: the only wall-clock times
    lower_bound_s   (1.1) lower bound of the objective (makespan or total), in seconds
    gap             (1.1) (objective - lower_bound_s) / objective of the routes
    allocator       (1.1) {method: "pyvrp" | "pyvrp+milp", seed, runs, iterations}

In default mode ``milp`` describes the heuristic run (status ``"heuristic"``, ``solves``
= PyVRP runs, ``bound`` the combinatorial lower bound); no MILP is solved.

Everything but ``timings`` is deterministic for given inputs in default mode (an
iteration budget, no wall-clock limit); ``--exact`` is deterministic when the MILP
finishes within its time limit.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stlmission.allocation.schedule import Route
from stlmission.kernel.artefacts import canonical_sha256
from stlmission.kernel.artefacts.codec import JsonCodec, meta, omit_none
from stlmission.maths.dynamics import Waypoints
from stlmission.model.scene import Scene


@dataclass(frozen=True)
class MilpStats(JsonCodec):
    """What the allocation MILP reported (see :mod:`stlmission.allocation.milp`).

    ``bound`` and ``gap`` are ``None`` when the solver gave no finite bound.
    """

    status: str
    proven_optimal: bool
    objective_value: float
    model_objective: float
    bound: float | None
    gap: float | None
    subtours_repaired: int
    relocations: int
    cuts_added: int
    solves: int
    backend: str


@dataclass(frozen=True, eq=False)
class InitialGuess(JsonCodec):
    """One drone's initial-guess trajectory over the whole horizon."""

    drone: str
    waypoints: Waypoints


@dataclass(frozen=True, eq=False)
class Allocation(JsonCodec):
    """Which drone does which task, in which order and when, plus initial guesses.

    Equality compares the canonical JSON of :meth:`to_dict` without ``timings``
    (trajectories are numpy arrays, which dataclass equality cannot compare).
    """

    scene: Scene
    objective: str
    mode: str
    milp: MilpStats
    routes: tuple[Route, ...]
    initial_guess: tuple[InitialGuess, ...]
    stretch_factor: float
    notes: tuple[str, ...] = ()
    timings: dict[str, float] = field(default_factory=dict)
    lower_bound_s: float | None = field(default=None, metadata=meta(omit_if=omit_none))
    gap: float | None = field(default=None, metadata=meta(omit_if=omit_none))
    allocator: dict[str, Any] | None = field(default=None, metadata=meta(omit_if=omit_none))

    #: Written after the fields, ignored on reading.
    __json_derived__ = ("makespan_s",)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Allocation):
            return NotImplemented

        mine, theirs = self.to_dict(), other.to_dict()
        mine.pop("timings")
        theirs.pop("timings")
        return canonical_sha256(mine) == canonical_sha256(theirs)

    __hash__ = None  # type: ignore[assignment]

    @property
    def makespan_s(self) -> float:
        """Latest return home."""
        return max((r.return_s for r in self.routes), default=0.0)

    def route(self, drone: str) -> Route:
        for r in self.routes:
            if r.drone == drone:
                return r
        raise KeyError(drone)

    def guess(self, drone: str) -> Waypoints:
        for g in self.initial_guess:
            if g.drone == drone:
                return g.waypoints
        raise KeyError(drone)

    def summary(self) -> str:
        """One short paragraph for humans: the tours, the bound, and the MILP if one ran.

        Only one gap is given: how far the makespan (or total) is above the lower bound.
        """
        per = ", ".join(f"{r.drone} {len(r.visits)} (back {r.return_s:g} s)" for r in self.routes)
        method = "PyVRP" if self.milp.status == "heuristic" else "PyVRP then MILP"
        parts = [
            f"allocation ({method}, minimising {self.objective}): makespan "
            f"{self.makespan_s:g} s; tasks per drone: {per}"
        ]
        if self.milp.status != "heuristic":
            status = self.milp.status.replace("_", " ")
            proven = (
                "proven optimal" if self.milp.proven_optimal else f"{status}, not proven optimal"
            )
            repaired = (
                f", {self.milp.subtours_repaired} subtours repaired"
                if self.milp.subtours_repaired
                else ""
            )
            parts.append(f"MILP: {proven}, {self.milp.cuts_added} lazy subtour cuts{repaired}")
        if self.lower_bound_s is not None:
            above = f"{100 * (self.gap or 0.0):.1f} % above it"
            parts.append(f"lower bound {self.lower_bound_s:g} s ({above})")
        if self.stretch_factor > 1:
            parts.append(f"schedule stretched x{self.stretch_factor:.3g}")
        total = self.timings.get("total_s")
        parts.append("done" + (f" in {total:.2f} s" if total is not None else ""))
        warnings = [f"WARNING: {n}" for n in self.notes if n.startswith("no allocation")]
        return "; ".join(parts + warnings)
