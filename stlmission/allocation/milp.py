r"""The allocation MILP (the seed paper's formulation (4), extended), on cost matrices.

``stlmission allocate --exact`` runs it in exact mode on the schedule's grid-rounded
times, warm-started from the default allocator's tours
(:mod:`~stlmission.allocation.heuristic`); every solve starts from known tours (given,
or a makespan-aware insertion), so a time or node limit returns them or better, never
"no solution". Default mode (subtour repair) is kept for benchmarks.

Per drone :math:`d \in \mathcal D` the local nodes are :math:`0` (its depot
:math:`o_d`) and the task nodes :math:`1..n` (a pylon target is one node, a blade scan
two, one per direction; :math:`\mathcal N(t)` are the nodes of task :math:`t`). The arcs
:math:`\mathcal A` are all ordered pairs :math:`(i, j)`, :math:`i \ne j`, except between
the two directions of one scan, plus the self-loop :math:`(0, 0)` meaning "the drone
stays home". With binaries :math:`z_{ij|d}` and weights :math:`w_{ij|d}` (flight time
plus the window of :math:`j`, see :mod:`stlmission.allocation.graph`):

.. math::

    \min\; & \textstyle \sum_{d}\sum_{(i,j)\in\mathcal A} w_{ij|d} z_{ij|d}
        && \text{(objective "total")} \\
    \text{or}\;\min\; & M + \varepsilon \textstyle\sum_{d,(i,j)} w_{ij|d} z_{ij|d},
        \quad M \ge \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d}\;\forall d
        && \text{(objective "makespan")} \\
    \text{s.t.}\;
    & \textstyle\sum_i z_{ij|d} = \sum_k z_{jk|d} && \forall d, j \ge 1
        \;\text{(flow conservation)} \\
    & \textstyle\sum_d \sum_{j\in\mathcal N(t)} \sum_i z_{ij|d} = 1 && \forall t
        \;\text{(coverage: exactly once, either direction of a scan)} \\
    & \textstyle\sum_{j\in\mathcal N(t)} \sum_i z_{ij|d} \le 1 && \forall d, t
        \;\text{(a drone does a task at most once)} \\
    & \textstyle\sum_j z_{0j|d} = 1,\; \sum_i z_{i0|d} = 1 && \forall d
        \;\text{(leave and return to the own depot once)} \\
    & \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d} \le E_d && \forall d
        \;\text{(optional endurance)} \\
    & \textstyle\sum_{(i,j)} w_{ij|d} z_{ij|d} \le T_N && \forall d
        \;\text{(deadline; objective "total" only, where it makes the fleet share)}

with :math:`\varepsilon = 10^{-3}/|\mathcal D|`, so the total breaks ties between
allocations of (nearly) equal makespan without trading makespan for it. The
"at most once" rows are not in the seed's model: with weights that obey the triangle
inequality and positive windows, a second visit never pays, so they cut nothing useful
and tighten the LP relaxation; they also give every node at most one successor, which
makes subtours easy to read off.

Subtours. Nothing above forbids a cycle that avoids the depot. *Default mode* (the
seed's) keeps the model as is and repairs the solution: each subtour of drone :math:`d`
is opened at one of its arcs (and, when it contains scans, possibly traversed backwards
with every scan's direction flipped) and inserted between two consecutive stops of
:math:`d`'s depot tour, choosing the opening, orientation and position of least added
time (cheapest insertion); subtours are inserted in order of their smallest node.
The model's optimum is a lower bound of the true one (the model is a relaxation), so
the reported bound stays valid and the gap measures the repair's cost.
*Exact mode* adds lazy subtour-elimination cuts: after each solve, for every subtour
over the task set :math:`S` and every drone,

.. math::

    \textstyle\sum_{i, j \in \mathcal N(S)} z_{ij|d} \le |S| - 1,

valid because a drone does each task at most once, so the nodes of :math:`S` it uses
form paths, never a cycle. The generalised (GSEC) form

.. math::

    \textstyle\sum_{i \notin \mathcal N(S),\, j \in \mathcal N(S)} z_{ij|d}
    \;\ge\; \sum_{j\in\mathcal N(t)} \sum_i z_{ij|d}
    \qquad \forall t \in S

("a drone doing a task of :math:`S` enters :math:`S` from outside") is what is actually
added: since a drone visits only a subset of the tasks, it is much stronger than the
:math:`|S|-1` form (measured: 13 tasks x 3 drones proven in ~1 s instead of not within
40 s). Exact mode also adds it up front for :math:`S` = all tasks, which reads
:math:`\sum_{j \ge 1} z_{0j|d} \ge` (in-degree of any task): a drone doing anything
leaves its depot for a task, the commonest subtour pattern being an idle drone whose
tasks form a cycle away from home. Rounds are first solved at a loose gap
(``LOOSE_GAP``) and, once a round has no subtour, at the tight ``MIP_REL_GAP`` until a
tight round has none either. The repaired solution of the previous round satisfies
every cut and is passed to HiGHS as a starting incumbent. The loop stops when a solve
has no subtour, which proves the model's optimum (within the MIP gap), or at the time
limit, returning the best repaired solution and the last dual bound.

Both modes finish with a relocation local search (:func:`improve_tours`: move one
task, either direction, to its best place in any tour while the objective drops),
except when exact mode has proven its solution optimal.

Makespan in default mode is stopped at ``DEFAULT_MAKESPAN_GAP`` or after
``DEFAULT_MAKESPAN_NODES`` branch-and-bound nodes, a deterministic work limit: the
makespan LP bound is weak and HiGHS can spend minutes on the last percent of a model
whose solution is repaired anyway.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from stlmission.allocation.milp_model import (
    FloatArray,
    IntArray,
    Objective,
    build_model,
    encode_tours,
    objective_of,
    subtour_cuts,
)
from stlmission.allocation.milp_solver import Backend, MilpSolver
from stlmission.allocation.milp_tours import improve_tours, known_tours, repair_tours
from stlmission.kernel.errors import InfeasibleError

#: Public names (the model is in :mod:`~stlmission.allocation.milp_model`, the solver
#: backends in :mod:`~stlmission.allocation.milp_solver`, tour decoding, repair and
#: relocation in :mod:`~stlmission.allocation.milp_tours`).
__all__ = [
    "DEFAULT_MAKESPAN_GAP",
    "DEFAULT_MAKESPAN_NODES",
    "LOOSE_GAP",
    "MIP_REL_GAP",
    "MilpOutcome",
    "solve_allocation",
]

#: Relative MIP gap at which HiGHS stops (its default is 1e-4).
MIP_REL_GAP = 1e-6
#: Gap of the first lazy-cut rounds of exact mode.
LOOSE_GAP = 2e-2
#: Gap of default mode under the makespan objective. Makespan MILPs have weak LP bounds
#: and HiGHS can spend minutes closing the last percent; default mode's model is a
#: relaxation whose solution is repaired anyway, so proving it to 1e-6 buys nothing.
#: Stopping on a gap (not a time limit) also keeps the result deterministic.
DEFAULT_MAKESPAN_GAP = 3e-2
#: Branch-and-bound node limit of default mode under makespan: a deterministic work
#: limit (unlike a time limit), after which the incumbent is repaired and improved.
#: The root node alone does as well on our missions: NREL 5-MW, 3 drones, makespan
#: 216 s in 3.0 s against 215 s in 6.7 s with 200 nodes; 6 drones x 41 tasks, 202 s
#: in 15 s against 202 s after the 30 s time limit (which is not deterministic).
DEFAULT_MAKESPAN_NODES = 1


@dataclass(frozen=True)
class MilpOutcome:
    """Tours and solver statistics.

    ``tours[d]`` lists drone ``d``'s local task nodes (1..n) in visiting order, after
    any repair. ``objective_value`` is the objective of those tours; ``model_objective``
    the last solve's objective (a lower bound in default mode); ``bound`` HiGHS' dual
    bound; ``gap`` = (objective_value - bound) / max(|objective_value|, 1e-9).
    """

    tours: tuple[tuple[int, ...], ...]
    status: str
    proven_optimal: bool
    objective_value: float
    model_objective: float
    bound: float
    gap: float
    subtours_repaired: int
    relocations: int
    cuts_added: int
    solves: int
    wall_s: float


def solve_allocation(
    weights: FloatArray,
    node_task: IntArray,
    twins: IntArray,
    *,
    objective: Objective = "makespan",
    exact: bool = False,
    time_limit_s: float = 30.0,
    endurance_s: list[float | None] | None = None,
    deadline_s: float | None = None,
    backend: Backend = "highspy",
    improve: bool = True,
    start_tours: Sequence[Sequence[int]] | None = None,
) -> MilpOutcome:
    """Solve the allocation MILP on the weights ``(D, n+1, n+1)`` (see module docs).

    Parameters
    ----------
    weights
        :math:`w_{ij|d}` over local nodes (0 = drone ``d``'s depot).
    node_task
        (n,) task index of each task node 1..n.
    twins
        (n+1,) local index of the other direction of a scan node, -1 otherwise.
    objective, exact, time_limit_s
        See :func:`stlmission.allocation.allocate`. The time limit covers all rounds.
    endurance_s
        Per-drone tour-time limit, or None.
    deadline_s
        Tour-time limit of every drone under ``objective="total"`` (ignored for makespan,
        where it is implied by the schedule check).
    backend
        ``"highspy"`` builds the sparse model once and adds cuts in place; ``"cvxpy"``
        builds the same model through cvxpy (re-built every round).
    start_tours
        A known solution (every task once), passed to HiGHS as its first incumbent and
        returned when the solver finds nothing better within its limits. Without it, the
        makespan-aware insertion of :func:`~stlmission.allocation.heuristic.
        insertion_start` is used, so a time or node limit never means "no solution".

    Raises
    ------
    InfeasibleError
        HiGHS proved the model infeasible (endurance or deadline limits too tight).
    """
    began = time.perf_counter()
    weights = np.asarray(weights, dtype=float)
    drones = weights.shape[0]
    node_task = np.asarray(node_task, dtype=np.int64)
    twins = np.asarray(twins, dtype=np.int64)
    n_tasks = int(node_task.max()) + 1 if len(node_task) else 0
    endurance: list[float | None] = (
        list(endurance_s) if endurance_s is not None else [None] * drones
    )
    model = build_model(weights, node_task, n_tasks, twins, objective, endurance, deadline_s, exact)
    solver = MilpSolver(model, backend)
    if objective == "makespan" and not exact:
        solver.node_limit = DEFAULT_MAKESPAN_NODES
    known = known_tours(weights, node_task, twins, start_tours)
    start: FloatArray | None = encode_tours(model, known, weights, objective)
    rounds = _Rounds(known, objective_of(weights, known, objective))
    n_arcs = len(model.tails)
    task_nodes = [np.flatnonzero(node_task == t) + 1 for t in range(n_tasks)]
    # Exact mode: cut rounds at a loose gap are much cheaper; once a round has no
    # subtour, tighten the gap and continue until a tight round has none either.
    gap_now = MIP_REL_GAP if objective == "total" else DEFAULT_MAKESPAN_GAP
    if exact:
        gap_now = LOOSE_GAP
    while True:
        remaining = time_limit_s - (time.perf_counter() - began)
        status, x, rounds.model_objective, round_bound = solver.solve(remaining, start, gap_now)
        rounds.status = status
        rounds.solves += 1
        # Every round's model relaxes the final one: its dual bound stays valid.
        if math.isfinite(round_bound):
            rounds.bound = max(rounds.bound, round_bound)
        if x is None:
            rounds.status = _status_without_solution(status)
            break
        tours, subs, repaired = repair_tours(model, x, weights, twins)
        if improve and not (exact and status == "optimal" and not any(subs)):
            tours, moved = improve_tours(weights, tours, twins, objective)
            rounds.relocations += moved
        value = objective_of(weights, tours, objective)
        if value < rounds.best_value - 1e-9:
            rounds.best_value, rounds.best_tours = value, tours
        n_sub = sum(len(s) for s in subs)
        if not exact:
            rounds.repaired = repaired
            rounds.proven = status == "optimal" and n_sub == 0
            break
        if n_sub == 0 and gap_now > MIP_REL_GAP:
            gap_now = MIP_REL_GAP
            start = encode_tours(model, tours, weights, objective)
            continue
        if n_sub == 0:
            rounds.proven = status == "optimal"
            rounds.best_value, rounds.best_tours = value, tours
            break
        if time.perf_counter() - began >= time_limit_s:
            rounds.repaired = repaired
            rounds.status = "time_limit"
            break
        for arcs_used, coef in subtour_cuts(model, subs, node_task, task_nodes):
            for d in range(drones):
                solver.add_cut(d * n_arcs + arcs_used, coef, 0.0)
                rounds.cuts += 1
        # The best repaired tours satisfy every cut: a warm start for the next round.
        start = encode_tours(model, rounds.best_tours, weights, objective)
    return rounds.outcome(began)


def _status_without_solution(status: str) -> str:
    """The status of a round in which HiGHS returned no solution.

    Raises
    ------
    InfeasibleError
        HiGHS proved the model infeasible.
    """
    if status == "infeasible":
        raise InfeasibleError(
            "no allocation satisfies the limits (proved by the MILP): in every allocation "
            "some drone would be home after its limit (its endurance_s, or horizon_s)"
            "; lengthen horizon_s, add drones, allow more endurance_s or use faster drones"
        )
    # A limit hit before HiGHS found anything: the known tours stand.
    return "time_limit" if status == "optimal" else status


@dataclass
class _Rounds:
    """What the solve, repair and cut rounds of :func:`solve_allocation` found so far:
    the best tours and their objective, the last status and model objective, the best
    dual bound, whether the tours are proven optimal, and the counters."""

    best_tours: list[list[int]]
    best_value: float
    status: str = "unknown"
    model_objective: float = math.nan
    bound: float = -math.inf
    proven: bool = False
    cuts: int = 0
    solves: int = 0
    repaired: int = 0
    relocations: int = 0

    def outcome(self, began: float) -> MilpOutcome:
        """The outcome, with the gap of the best tours to the bound (``began``: the
        ``time.perf_counter()`` at the start of the solve)."""
        bound, best_value = self.bound, self.best_value
        if self.proven:
            bound = min(bound, best_value) if math.isfinite(bound) else best_value
        gap = (
            max(0.0, (best_value - bound) / max(abs(best_value), 1e-9))
            if math.isfinite(bound)
            else math.inf
        )
        return MilpOutcome(
            tours=tuple(tuple(t) for t in self.best_tours),
            status=self.status,
            proven_optimal=self.proven,
            objective_value=best_value,
            model_objective=self.model_objective,
            bound=bound,
            gap=gap,
            subtours_repaired=self.repaired,
            relocations=self.relocations,
            cuts_added=self.cuts,
            solves=self.solves,
            wall_s=time.perf_counter() - began,
        )
