r"""The default allocator: PyVRP's iterated local search, min–max by a duration-limit search.

The problem handed to it (:class:`RoutingProblem`) is the allocation MILP's, on the
*schedule's* times: :math:`R_{ij|d} = T\lceil \sigma f_{ij|d} / T\rceil + W_j` (flight
time rounded up to the segment grid :math:`T`, stretch :math:`\sigma`, window
:math:`W_j`, a multiple of :math:`T`). Because every window starts on the grid and lasts
a multiple of :math:`T`, the schedule of :mod:`~stlmission.allocation.schedule` is
additive in these weights: a tour's cost *is* the drone's grid-rounded return time, so a
tour-time limit :math:`E_d` (endurance, horizon) holds in the schedule exactly when
:math:`\sum R \le E_d`.

PyVRP model. One vehicle type per drone (its own start/end depot and its own
duration/distance matrix, a *profile*); one client per task node; the two directions of
a blade scan are optional clients in one required *client group* (exactly one is
visited). Distance = duration = :math:`R` in milliseconds; the drone's limit is the
vehicle type's ``shift_duration``.

Min–max makespan. PyVRP minimises the total. The makespan is minimised by a bisection on
a common limit :math:`L` applied as ``shift_duration`` (capped by each drone's own
limit): start from the min-sum solution (makespan :math:`M_0`) and the combinatorial
lower bound :math:`B` (:func:`lower_bound`), try :math:`L` = the grid point halfway
between them, warm-started from the best solution so far; a feasible result lowers the
upper end to its makespan, a failure raises the lower end (heuristically: a failure
proves nothing). Stops when the two ends are one grid step apart. Each PyVRP run stops
after ``iterations`` iterations or ``no_improvement`` iterations without improvement,
with a fixed seed — never on wall-clock time, so the result is the same on any machine
and under any load.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import pairwise
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.allocation.schedule import ceil_to_grid
from stlmission.kernel._types import FloatArray

IntArray = NDArray[np.int64]

#: Integer time unit of the PyVRP model, in seconds (schedule times are grid multiples).
UNIT_S = 1e-3
#: Stand-in for "no limit" in PyVRP's integer fields.
FORBIDDEN = 10**12
#: First step of the makespan descent, as a fraction of the start's makespan.
JUMP_FRACTION = 0.05
#: Granular neighbourhood size of PyVRP's local search.
NEIGHBOURS = 20


@dataclass(frozen=True)
class HeuristicSettings:
    """Budget of the default allocator (deterministic: no wall-clock limit).

    Parameters
    ----------
    seed
        PyVRP's random seed.
    iterations
        Most iterations of one PyVRP run.
    no_improvement
        A run also stops after this many iterations without a better solution.
    max_rounds
        Most runs of the min–max bisection (after the first, min-sum, run).
    """

    seed: int = 0
    iterations: int = 500
    no_improvement: int = 150
    max_rounds: int = 12

    def __post_init__(self) -> None:
        if self.seed < 0:
            raise ValueError("Expected seed >= 0.")
        if self.iterations < 1:
            raise ValueError("Expected iterations >= 1.")
        if self.no_improvement < 1:
            raise ValueError("Expected no_improvement >= 1.")
        if self.max_rounds < 0:
            raise ValueError("Expected max_rounds >= 0.")


@dataclass(frozen=True, eq=False)
class RoutingProblem:
    """Tours to find: every task once, each drone from and back to its depot.

    Attributes
    ----------
    weights
        (D, n+1, n+1) schedule times :math:`R_{ij|d}` (local node 0 = the drone's depot);
        ``weights[d, 0, 0]`` is the cost of drone ``d`` staying idle (0, or its flight
        home when replanning).
    node_task
        (n,) task index of local node ``k + 1``.
    twins
        (n+1,) the other direction of a scan node, -1 otherwise.
    limit_s
        (D,) most tour time of each drone (endurance and horizon; ``inf`` = none).
    step_s
        The segment grid :math:`T`; tour times are multiples of it.
    """

    weights: FloatArray
    node_task: IntArray
    twins: IntArray
    limit_s: FloatArray
    step_s: float

    @property
    def drones(self) -> int:
        return int(self.weights.shape[0])

    @property
    def n_tasks(self) -> int:
        return int(self.node_task.max()) + 1 if len(self.node_task) else 0

    def task_nodes(self) -> list[list[int]]:
        """Local nodes of each task (one for a pylon, two for a scan)."""
        out: list[list[int]] = [[] for _ in range(self.n_tasks)]
        for k, t in enumerate(self.node_task.tolist(), start=1):
            out[t].append(k)
        return out

    def tour_cost(self, d: int, tour: Sequence[int]) -> float:
        """Drone ``d``'s tour time (its grid-rounded return), :math:`\\sum R`."""
        if not tour:
            return float(self.weights[d, 0, 0])
        seq = [0, *tour, 0]
        w = self.weights[d]
        return float(sum(w[a, b] for a, b in pairwise(seq)))

    def costs(self, tours: Sequence[Sequence[int]]) -> list[float]:
        return [self.tour_cost(d, t) for d, t in enumerate(tours)]

    def shortfall(self, tours: Sequence[Sequence[int]]) -> list[float]:
        """How far each drone's tour exceeds its limit (0 when within)."""
        return [max(0.0, c - lim) for c, lim in zip(self.costs(tours), self.limit_s)]


@dataclass(frozen=True)
class HeuristicOutcome:
    """Tours found, their makespan and total, and the work done."""

    tours: tuple[tuple[int, ...], ...]
    makespan_s: float
    total_s: float
    feasible: bool
    runs: int
    iterations: int


def lower_bound(problem: RoutingProblem) -> float:
    r"""A valid lower bound of the makespan, cheap to compute.

    The larger of (i) every task has to be done by someone, there and back:
    :math:`\max_t \min_{d, k \in \mathcal N(t)} (R_{0k|d} + R_{k0|d})`; (ii) every drone
    ends somewhere: :math:`\max_d \min(R_{00|d}, \min_k R_{0k|d} + R_{k0|d})` when idling
    costs (replanning); (iii) the fleet's total work over the drones: each task node
    visited is entered once, so the total is at least
    :math:`\sum_t \min_{d, k \in \mathcal N(t), i} R_{ik|d}`, and the makespan at least
    that divided by :math:`|\mathcal D|`; (iv) the assignment LP of
    :func:`_assignment_bound`, which accounts for the drones' different speeds.
    """
    w = problem.weights
    drones = problem.drones
    if not len(problem.node_task):
        return float(w[:, 0, 0].max()) if drones else 0.0
    there_back = w[:, 0, 1:] + w[:, 1:, 0]  # (D, n)
    bound = 0.0
    enter = np.where(np.isfinite(w), w, np.inf).copy()
    n = w.shape[1] - 1
    idx = np.arange(n + 1)
    enter[:, idx, idx] = np.inf
    for k in range(1, n + 1):
        twin = int(problem.twins[k])
        if twin >= 0:
            enter[:, twin, k] = np.inf
    cheapest_entry = enter[:, :, 1:].min(axis=1).min(axis=0)  # (n,)
    total = 0.0
    for nodes in problem.task_nodes():
        cols = [k - 1 for k in nodes]
        bound = max(bound, float(there_back[:, cols].min()))
        total += float(cheapest_entry[cols].min())
    idle = w[:, 0, 0]
    if np.any(idle > 0):
        each = np.minimum(idle, there_back.min(axis=1))
        bound = max(bound, float(each.max()))
    bound = max(bound, total / max(drones, 1))
    return max(bound, _assignment_bound(problem, enter))


def _assignment_bound(problem: RoutingProblem, enter: FloatArray) -> float:
    r"""The LP :math:`\min M` s.t. :math:`\sum_d x_{td} = 1`,
    :math:`\sum_t e_{td} x_{td} \le M`, :math:`x \ge 0`, with :math:`e_{td}` drone
    :math:`d`'s cheapest way into task :math:`t` (any predecessor, either direction): a
    drone's tour costs at least the entries of its tasks, so this relaxes the makespan
    problem and weighs the drones' speeds, unlike the total over the fleet size.
    """
    from scipy.optimize import linprog

    drones = problem.drones
    nodes_of = problem.task_nodes()
    tasks = len(nodes_of)
    cost = np.array(
        [[float(enter[d][:, nodes].min()) for d in range(drones)] for nodes in nodes_of]
    )  # (tasks, D)
    if not np.isfinite(cost).all():
        return 0.0
    n_x = tasks * drones
    c = np.zeros(n_x + 1)
    c[-1] = 1.0
    a_eq = np.zeros((tasks, n_x + 1))
    for t in range(tasks):
        a_eq[t, t * drones : (t + 1) * drones] = 1.0
    a_ub = np.zeros((drones, n_x + 1))
    for d in range(drones):
        a_ub[d, d:n_x:drones] = cost[:, d]
        a_ub[d, -1] = -1.0
    result = linprog(
        c, A_ub=a_ub, b_ub=np.zeros(drones), A_eq=a_eq, b_eq=np.ones(tasks), method="highs"
    )
    # The dual bound of an LP solved to optimality; round-off is covered by the margin.
    return float(result.fun) * (1 - 1e-9) if result.status == 0 else 0.0


def _data(problem: RoutingProblem, cap_ms: Sequence[int]) -> Any:
    import pyvrp

    w = problem.weights
    drones, size, _ = w.shape
    n = size - 1
    count = drones + n
    locations = [pyvrp.Location(0.0, 0.0) for _ in range(count)]
    depots = [pyvrp.Depot(d) for d in range(drones)]
    groups_of: dict[int, int] = {}
    groups: list[Any] = []
    for nodes in problem.task_nodes():
        if len(nodes) > 1:
            for k in nodes:
                groups_of[k] = len(groups)
            groups.append(pyvrp.ClientGroup([k - 1 for k in nodes], required=True))
    clients = [
        pyvrp.Client(drones + k - 1, required=k not in groups_of, group=groups_of.get(k))
        for k in range(1, n + 1)
    ]
    ms = np.rint(w / UNIT_S).astype(np.int64)
    # Arcs PyVRP never uses (to another drone's depot; between a scan's two directions,
    # which one client group never both visits) get a large but moderate cost: huge
    # values would skew PyVRP's penalty scaling.
    never = int(ms.max()) * 4 + 1
    matrices = []
    for d in range(drones):
        m = np.full((count, count), never, dtype=np.int64)
        m[drones:, drones:] = ms[d, 1:, 1:]
        m[d, drones:] = ms[d, 0, 1:]
        m[drones:, d] = ms[d, 1:, 0]
        np.fill_diagonal(m, 0)
        matrices.append(m)
    vehicle_types = [
        pyvrp.VehicleType(1, start_depot=d, end_depot=d, shift_duration=int(cap_ms[d]), profile=d)
        for d in range(drones)
    ]
    return pyvrp.ProblemData(locations, clients, depots, vehicle_types, matrices, matrices, groups)


def _tours_of(solution: Any, drones: int) -> list[list[int]]:
    tours: list[list[int]] = [[] for _ in range(drones)]
    for route in solution.routes():
        tours[route.vehicle_type()] = [a.idx + 1 for a in route if a.is_client()]
    return tours


def _to_ms(seconds: float) -> int:
    return int(FORBIDDEN if not math.isfinite(seconds) else round(seconds / UNIT_S))


def _score(problem: RoutingProblem, tours: Sequence[Sequence[int]]) -> tuple[float, float, float]:
    """(total excess over the limits, makespan, total): compared lexicographically."""
    costs = problem.costs(tours)
    return (sum(problem.shortfall(tours)), max(costs, default=0.0), sum(costs))


def _better(
    objective: str, new: tuple[float, float, float], old: tuple[float, float, float]
) -> bool:
    if objective == "total":
        return (new[0], new[2]) < (old[0] - 1e-9, old[2] - 1e-9) or (
            abs(new[0] - old[0]) <= 1e-9 and new[2] < old[2] - 1e-9
        )
    return new < old


def insertion_start(
    problem: RoutingProblem, partial: Sequence[Sequence[int]] | None = None
) -> list[list[int]]:
    """A balanced first solution: the tasks not in ``partial`` (default: none), in
    decreasing order of their cheapest there-and-back time, each inserted (either
    direction) where it raises (makespan, total) least.

    Deterministic: ties go to the first drone, position and node.
    """
    w = problem.weights
    drones = problem.drones
    tours = [list(partial[d]) if partial and d < len(partial) else [] for d in range(drones)]
    costs = problem.costs(tours)
    there_back = w[:, 0, 1:] + w[:, 1:, 0]
    nodes_of = problem.task_nodes()
    placed = {int(problem.node_task[k - 1]) for t in tours for k in t}
    order = sorted(
        (t for t in range(problem.n_tasks) if t not in placed),
        key=lambda t: -min(float(there_back[:, k - 1].min()) for k in nodes_of[t]),
    )
    for t in order:
        best: tuple[float, float, int, int, int] | None = None
        for d in range(drones):
            seq = np.array([0, *tours[d], 0])
            others = max((c for e, c in enumerate(costs) if e != d), default=0.0)
            rest = sum(costs) - costs[d]
            for k in nodes_of[t]:
                delta = w[d, seq[:-1], k] + w[d, k, seq[1:]] - w[d, seq[:-1], seq[1:]]
                pos = int(np.argmin(delta))
                new = costs[d] + float(delta[pos])
                key = (max(others, new), rest + new, d, pos, k)
                if best is None or key[:2] < best[:2]:
                    best = key
        assert best is not None
        _, _, d, pos, k = best
        tours[d].insert(pos, k)
        costs[d] = problem.tour_cost(d, tours[d])
    return tours


def solve_routing(
    problem: RoutingProblem,
    *,
    objective: str = "makespan",
    settings: HeuristicSettings | None = None,
    start: Sequence[Sequence[int]] | None = None,
) -> HeuristicOutcome:
    """Tours for ``problem``: min–max makespan (or min total) within the limits.

    ``start`` (tours over the same local nodes, each task at most once; replanning
    passes the old plan's remaining order) is completed by :func:`insertion_start` and
    used as the first run's initial solution. When no run finds tours within the limits, the
    tours of least total excess are returned with ``feasible=False``.
    """
    from pyvrp import Route, Solution, solve
    from pyvrp.stop import MaxIterations, MultipleCriteria, NoImprovement

    settings = settings or HeuristicSettings()
    drones = problem.drones
    if not len(problem.node_task):
        empty = tuple(() for _ in range(drones))
        costs = problem.costs(empty)
        return HeuristicOutcome(empty, max(costs, default=0.0), sum(costs), True, 0, 0)
    step = problem.step_s
    runs = iterations = 0
    params = _params()

    def run(cap_s: float, initial: Sequence[Sequence[int]]) -> list[list[int]]:
        nonlocal runs, iterations
        caps = [_to_ms(min(cap_s, float(lim))) for lim in problem.limit_s]
        data = _data(problem, caps)
        stop = MultipleCriteria(
            [MaxIterations(settings.iterations), NoImprovement(settings.no_improvement)]
        )
        init = Solution(
            data, [Route(data, [k - 1 for k in t], d) for d, t in enumerate(initial) if t]
        )
        with warnings.catch_warnings():
            # Expected whenever a limit below the optimum is tried: PyVRP then warns
            # that its penalties hit their maximum. The outcome is checked below.
            warnings.simplefilter("ignore")
            result = solve(
                data,
                stop,
                seed=settings.seed,
                collect_stats=False,
                display=False,
                params=params,
                initial_solution=init,
            )
        runs += 1
        iterations += int(result.num_iterations)
        return _tours_of(result.best, drones)

    initial = insertion_start(problem, start)
    best, best_score = initial, _score(problem, initial)
    first_cap = math.inf if objective == "total" else best_score[1]
    trial = run(first_cap, best)
    if _better(objective, _score(problem, trial), best_score):
        best, best_score = trial, _score(problem, trial)
    if objective == "makespan" and best_score[0] > 0.0:
        # A balanced start can leave a drone beyond its own limit where the min-sum run
        # under each drone's own limit fits (NREL 5-MW, endurance 150/200/260/300 s:
        # makespan start e1 30 s over, min-sum within every limit); descend from there.
        trial = run(math.inf, best)
        if _better(objective, _score(problem, trial), best_score):
            best, best_score = trial, _score(problem, trial)
    if objective == "makespan" or best_score[0] > 0.0:
        # Galloping descent on the common limit: try a step of ``jump`` below the best
        # makespan; success keeps the step, failure halves it, down to one grid step.
        # Also for "total" when the limits are not met: a lower makespan is then the
        # best hope of fitting them.
        low = lower_bound(problem)
        jump = step * max(1.0, math.floor(JUMP_FRACTION * best_score[1] / step))
        for _ in range(settings.max_rounds):
            cap = best_score[1] - jump
            if cap < low - 1e-9:
                if jump <= step + 1e-9:
                    break
                jump = step * max(1.0, math.floor(jump / 2 / step))
                continue
            trial = run(cap, best)
            score = _score(problem, trial)
            if score[:2] < best_score[:2] and (score[0] > 0.0 or score[1] <= cap + 1e-9):
                best, best_score = trial, score
            elif jump <= step + 1e-9:
                break
            else:
                jump = step * max(1.0, math.floor(jump / 2 / step))
    costs = problem.costs(best)
    return HeuristicOutcome(
        tuple(tuple(t) for t in best),
        max(costs),
        sum(costs),
        best_score[0] == 0.0,
        runs,
        iterations,
    )


def _params() -> Any:
    from pyvrp import IteratedLocalSearchParams, SolveParams
    from pyvrp import search as s

    # Only the operators that apply to this problem (no loads, shipments or reloads).
    operators: list[Any] = [
        s.Relocate1,
        s.Relocate2,
        s.Swap11,
        s.Swap21,
        s.SwapTails,
        s.ReplaceGroup,
    ]
    return SolveParams(
        ils=IteratedLocalSearchParams(exhaustive_on_best=False),
        neighbourhood=s.NeighbourhoodParams(num_neighbours=NEIGHBOURS),
        operators=operators,
    )


def grid_weights(
    flight: FloatArray,
    windows: FloatArray,
    step_s: float,
    stretch: float = 1.0,
    start_offset_s: Sequence[float] | None = None,
) -> FloatArray:
    r"""Schedule times :math:`R_{ij|d} = T\lceil (o_d[i=0] + \sigma f_{ij|d}) / T\rceil + W_j`.

    ``flight`` (D, n+1, n+1) are the flight times (ramps included), ``windows`` (n+1,)
    the nodes' windows (0 for the depot), ``start_offset_s`` (D,) the time at which each
    drone can leave its depot (0 at take-off; when replanning, its hold or braking time:
    the first leg then starts off the grid). ``R[d, 0, 0]``, the cost of staying idle,
    is the rounded offset plus ``flight[d, 0, 0]`` (0 at take-off; the flight home from
    the current position when replanning).
    """
    flight = np.asarray(flight, dtype=float)
    drones = flight.shape[0]
    offsets = np.zeros(drones) if start_offset_s is None else np.asarray(start_offset_s, float)
    times = stretch * flight
    times[:, 0, :] += offsets[:, None]
    grid = step_s * np.ceil(times / step_s - 1e-9)
    out = grid + np.asarray(windows, dtype=float)[None, None, :]
    for d in range(drones):
        out[d, 0, 0] = ceil_to_grid(float(times[d, 0, 0]), step_s)
    return out
