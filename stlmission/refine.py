r"""Trajectory refinement: maximise STL robustness over motion primitives (seed problem (3)).

Decision variables are every drone's waypoints :math:`p_k, v_k` every ``segment_time_s``
(:mod:`stlmission.dynamics`); the robustness is evaluated on samples every
``sample_period_s`` that are *linear* in the waypoints, so every predicate is a cheap
expression of the variables.

Fixed-allocation mode (the default)
-----------------------------------
The allocation fixes which drone does which task and when, so the ◇ and ∨ of the
mission formula collapse to known drones and windows and the formula becomes a
conjunction of □ clauses, i.e. a *minimum* over (clause, sample) terms. Instead of
smoothing that minimum (whose log-sum-exp bias grows with log(n)/k over thousands of
samples), we maximise it exactly in epigraph form:

.. math::

    \max_{p, v, r} \; r - \mu R(p, v) \quad \text{s.t.} \quad
        r \le \rho_i(p, v) \;\; \forall \text{ terms } i, \quad
        \text{dynamics and limits (linear, exact)},

where :math:`R` is a small acceleration-effort regulariser that makes the optimum
unique. Every term is exact: the only maxima left are ``out_box`` (outside across one of
six faces), where each (sample, obstacle) term keeps the face its reference sample is
furthest out on — a linear constraint implying the exact one, as fixing the binaries of
a big-M MILP would — and user clauses, which are unfolded through their ∧ and □ and use
the *sound* smooth under-approximation of :mod:`stlmission.stl.smooth` only for what
remains (∨, ◇, ¬, U). Hence the optimum's :math:`r` is a lower bound of the exact
robustness of the fixed formula, itself a lower bound of the full formula's (◇/∨ only
take maxima). The threshold ζ is not a constraint: the NLP stays feasible, and a plan
below ζ is still produced and reported as such.

Obstacle and separation terms far from the initial guess are left out of the NLP
(pruning), then checked exactly on the solution; terms that turned out active are added,
obstacle faces are re-selected from the solution, and the NLP is re-solved,
warm-started, until no term is missing and new faces no longer raise r.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.dynamics import (
    ACCEL_DELTA_FACTOR,
    VELOCITY_GAIN,
    Limits,
    Waypoints,
    shape_coefficients,
)
from stlmission.plan import DronePlan, Plan, SolverStats, TaskWindow
from stlmission.scene import Scene
from stlmission.spec import (
    build_spec,
    evaluate_clauses,
    scan_body,
    scan_ends,
    trace_of,
)

FloatArray = NDArray[np.float64]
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
        Obstacle and separation terms whose initial-guess value exceeds this are left
        out of the first round (``None``: a tenth of the workspace diagonal, at least
        five separations).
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

    def __post_init__(self) -> None:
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
    start velocity must be zero.
    """

    scene: Scene
    windows: tuple[TaskWindow, ...]
    guesses: Mapping[str, Waypoints]
    home_from_s: Mapping[str, float]
    start_time_s: float = 0.0
    start: Mapping[str, StartState] = field(default_factory=dict)
    hold_until_s: Mapping[str, float] = field(default_factory=dict)


def sampling_matrices(
    segments: int, per_segment: int, segment_time_s: float
) -> tuple[Any, Any, Any, Any]:
    """Sparse maps from waypoints to samples: ``S = Ap @ P + Av @ V``, ``W = Bp @ P + Bv @ V``.

    S and W are the positions and velocities at the ``segments·per_segment + 1`` sample
    times. Inside segment k at :math:`\\tau`, with :math:`\\Delta = p_{k+1} - p_k - T v_k`:
    :math:`p = p_k(1 - s) + p_{k+1}s + v_k T(\\tau - s)` and
    :math:`v = v_k(1 - s') + (p_{k+1} - p_k)s'/T` where :math:`s' = ds/d\\tau`.
    """
    import scipy.sparse as sp

    T = segment_time_s
    n = segments * per_segment + 1
    tau = np.arange(per_segment) / per_segment
    s, ds, _ = shape_coefficients(tau)
    rows, cols = [], []
    ap, av, bp, bv = [], [], [], []
    for k in range(segments):
        for j in range(per_segment):
            i = k * per_segment + j
            rows += [i, i]
            cols += [k, k + 1]
            ap += [1.0 - s[j], s[j]]
            av += [T * (tau[j] - s[j]), 0.0]
            bp += [-ds[j] / T, ds[j] / T]
            bv += [1.0 - ds[j], 0.0]
    rows += [n - 1]
    cols += [segments]
    ap += [1.0]
    av += [0.0]
    bp += [0.0]
    bv += [1.0]
    shape = (n, segments + 1)

    def build(values: list[float]) -> Any:
        return sp.csc_matrix((values, (rows, cols)), shape=shape)

    return build(ap), build(av), build(bp), build(bv)


def _box_faces(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    return np.concatenate([lo - points, points - hi], axis=1)


class _SXModel:
    """A minimal modelling layer over CasADi SX: variables with bounds and constraints.

    casadi.Opti builds MX graphs; expanding them to SX for IPOPT cost more than the solve
    itself on our problems (18 s of 26 s on the mock-up), so the NLP is built in SX
    directly.
    """

    def __init__(self, ca: Any) -> None:
        self.ca = ca
        self._vars: list[Any] = []
        self._lbx: list[FloatArray] = []
        self._ubx: list[FloatArray] = []
        self._g: list[Any] = []
        self._lbg: list[FloatArray] = []
        self._ubg: list[FloatArray] = []

    def variable(self, rows: int, cols: int = 1, lower: Any = -np.inf, upper: Any = np.inf) -> Any:
        sym = self.ca.SX.sym(f"x{len(self._vars)}", rows, cols)
        self._vars.append(sym)
        # CasADi vectorises column-major.
        self._lbx.append(np.broadcast_to(np.asarray(lower, dtype=float), (rows, cols)).flatten("F"))
        self._ubx.append(np.broadcast_to(np.asarray(upper, dtype=float), (rows, cols)).flatten("F"))
        return sym

    def fix(self, sym: Any, row: int, values: Sequence[float]) -> None:
        """Fix one row of a matrix variable through its bounds."""
        index = next(i for i, v in enumerate(self._vars) if v is sym)
        rows = sym.shape[0]
        for j, value in enumerate(values):
            self._lbx[index][j * rows + row] = value
            self._ubx[index][j * rows + row] = value

    def constrain(self, expr: Any, lower: float = 0.0, upper: float = np.inf) -> None:
        flat = self.ca.vec(expr)
        if flat.numel() == 0:
            return
        self._g.append(flat)
        self._lbg.append(np.full(flat.numel(), lower))
        self._ubg.append(np.full(flat.numel(), upper))

    def at_least(self, expr: Any, bound: Any) -> None:
        """``expr >= bound`` elementwise (``bound`` may be the robustness variable)."""
        self.constrain(expr - bound)

    def equal(self, lhs: Any, rhs: Any) -> None:
        self.constrain(lhs - rhs, 0.0, 0.0)

    def bounded(self, lower: float, expr: Any, upper: float) -> None:
        self.constrain(expr, lower, upper)

    @property
    def x(self) -> Any:
        return self.ca.vertcat(*(self.ca.vec(v) for v in self._vars))

    @property
    def g(self) -> Any:
        return self.ca.vertcat(*self._g)

    def bounds(self) -> dict[str, FloatArray]:
        return {
            "lbx": np.concatenate(self._lbx),
            "ubx": np.concatenate(self._ubx),
            "lbg": np.concatenate(self._lbg),
            "ubg": np.concatenate(self._ubg),
        }

    def offsets(self, sym: Any) -> slice:
        start = 0
        for v in self._vars:
            if v is sym:
                return slice(start, start + v.numel())
            start += v.numel()
        raise KeyError("not a variable of this model")


class _FixedNLP:
    """The epigraph NLP of the fixed-allocation formula, built with casadi.Opti."""

    def __init__(
        self, problem: RefineProblem, settings: RefineSettings, progress: Progress | None
    ) -> None:
        import casadi as ca

        self.ca = ca
        self.problem = problem
        self.settings = settings
        self.progress = progress
        #: perf_counter time at which solving must stop (RefineSettings.time_limit_s).
        self.deadline: float | None = None
        scene = problem.scene
        self.mission = scene.mission
        solver = self.mission.solver
        self.T = solver.segment_time_s
        self.per_segment = solver.samples_per_segment
        self.dt = solver.sample_period_s
        first = next(iter(problem.guesses.values()))
        self.segments = first.segments
        self.times = problem.start_time_s + self.dt * np.arange(
            self.segments * self.per_segment + 1
        )
        maps = sampling_matrices(self.segments, self.per_segment, self.T)
        self.Ap, self.Av, self.Bp, self.Bv = (ca.DM(m) for m in maps)
        # The fine grid of the safety terms; every sample is on it (``fine_ratio`` apart).
        wanted = math.ceil(self.T * settings.check_rate_hz - 1e-9)
        self.fine_ratio = max(1, math.ceil(wanted / self.per_segment))
        fine_per_segment = self.fine_ratio * self.per_segment
        self.fine_times: FloatArray = problem.start_time_s + (
            self.T / fine_per_segment
        ) * np.arange(self.segments * fine_per_segment + 1, dtype=float)
        self.fine_maps = sampling_matrices(self.segments, fine_per_segment, self.T)[:2]
        self.names = [d.name for d in self.mission.fleet if d.name in problem.guesses]
        self.model = _SXModel(ca)
        self.r = self.model.variable(1)
        self.P: dict[str, Any] = {}
        self.V: dict[str, Any] = {}
        self.S: dict[str, Any] = {}
        self.W: dict[str, Any] = {}
        self.effort: list[Any] = []
        self.obstacle_faces: dict[tuple[str, int, int], int] = {}
        self.separation_terms: set[tuple[str, str, int]] = set()
        for name in self.names:
            self._drone(name)
        self._tasks()
        self._home()
        self._extra_clauses()

    # ------------------------------------------------------------------ construction
    def _drone(self, name: str) -> None:
        ca, model = self.ca, self.model
        drone = self.mission.drone(name)
        N, T = self.segments, self.T
        vmax = np.asarray(drone.max_velocity_mps)
        P = model.variable(N + 1, 3)
        V = model.variable(N + 1, 3, lower=-vmax, upper=vmax)
        start = self.problem.start.get(name, StartState(drone.home_m))
        model.fix(P, 0, start.position_m)
        model.fix(V, 0, start.velocity_mps)
        hold = self.problem.hold_until_s.get(name, -np.inf)
        for k in range(1, N + 1):
            if self.problem.start_time_s + k * T > hold + 1e-9:
                break
            model.fix(P, k, start.position_m)
            model.fix(V, k, (0.0, 0.0, 0.0))
        delta = P[1:, :] - P[:-1, :] - T * V[:-1, :]
        model.equal(V[1:, :], V[:-1, :] + (VELOCITY_GAIN / T) * delta)
        for j in range(3):
            dmax = ACCEL_DELTA_FACTOR * drone.max_acceleration_mps2[j] * T**2
            model.bounded(-dmax, delta[:, j], dmax)
            self.effort.append(ca.sumsqr(delta[:, j] / dmax) / N)
        S = self.Ap @ P + self.Av @ V
        W = self.Bp @ P + self.Bv @ V
        ws = self.mission.workspace
        for j in range(3):
            model.at_least(S[:, j] - ws.lo[j], self.r)
            model.at_least(ws.hi[j] - S[:, j], self.r)
        self.P[name], self.V[name], self.S[name], self.W[name] = P, V, S, W

    def _window_samples(self, start_s: float, end_s: float) -> NDArray[np.int64]:
        tol = 1e-9 * max(1.0, abs(end_s))
        return np.flatnonzero((self.times >= start_s - tol) & (self.times <= end_s + tol))

    def _in_box(self, S: Any, idx: NDArray[np.int64], lo: Any, hi: Any, bound: Any = None) -> None:
        if idx.size == 0:
            return
        rows = S[idx.tolist(), :]
        for j in range(3):
            self.model.at_least(rows[:, j] - lo[j], self.r if bound is None else bound)
            self.model.at_least(hi[j] - rows[:, j], self.r if bound is None else bound)

    def _task_weights(self) -> dict[str, float]:
        """Each task's weight over the mean weight of all top-level clauses.

        Weighted STL (see :mod:`stlmission.stl.weights`) scales a positive robustness by
        1/w̄ inside a conjunction, so requiring ``ρ/w̄ >= r`` means ``ρ >= w̄·r``: a
        heavier task must be satisfied with a larger margin. (For r < 0 the weighted
        semantics would be ``ρ >= r/w̄``; we keep the linear form, which only matters
        for plans that fail anyway, and the certificate uses the exact semantics.)
        """
        spec = build_spec(self.problem.scene)
        weights = {c.name: c.weight for c in spec.clauses}
        mean = sum(weights.values()) / len(weights)
        return {name: w / mean for name, w in weights.items()}

    def _tasks(self) -> None:
        scene = self.problem.scene
        pylons = {t.name: t for t in scene.pylons}
        scans = {s.name: s for s in scene.scans}
        weights = self._task_weights()
        for w in self.problem.windows:
            if w.drone not in self.S:
                continue
            S = self.S[w.drone]
            r = self.r * weights.get(w.task, 1.0)
            if w.task in pylons:
                t = pylons[w.task]
                idx = self._window_samples(w.start_s, w.start_s + t.dwell_s)
                self._in_box(S, idx, t.lo, t.hi, r)
                continue
            # The spec's own scan predicates (spec.scan_body, spec.scan_ends), unfolded
            # through □ and ∧ by _require, so the NLP and the exact evaluator agree.
            scan = scans[w.task]
            idx = self._window_samples(w.start_s, w.start_s + scan.dwell_s)
            if idx.size == 0:
                continue
            body = scan_body(scan, w.drone, self.T)
            for i in idx:
                self._require(body, int(i), r)
            first, last = scan_ends(scan, w.drone, w.reversed)
            self._require(first, int(idx[0]), r)
            self._require(last, int(idx[-1]), r)

    def _home(self) -> None:
        h = self.mission.home_half_size_m
        for name in self.names:
            home = np.asarray(self.mission.drone(name).home_m)
            start = self.problem.home_from_s.get(name, self.times[-1])
            end_from = self.mission.horizon_s - self.mission.home_hold_s
            idx = self._window_samples(min(start, end_from), self.times[-1])
            self._in_box(self.S[name], idx, home - h, home + h)

    def _extra_clauses(self) -> None:
        from stlmission.stl import parse

        for text in self.mission.extra_clauses:
            self._require(parse(text), 0)

    def _symbolic(self) -> None:
        """The environment and symbolic trace that _require compiles predicates on."""
        if hasattr(self, "_env"):
            return
        from stlmission.stl import Smoothing, SymbolicTrace

        self._env = build_spec(self.problem.scene).environment
        self._trace = SymbolicTrace(self.dt, positions=self.S, velocities=self.W)
        self._smoothing = Smoothing(k=self.settings.smoothing, mode="sound")
        self._signals: dict[Any, Any] = {}

    def _require(self, formula: Any, index: int, bound: Any = None) -> None:
        """Constrain ``bound <= ρ(formula, t_index)`` (``bound`` = r by default), exactly
        where the formula is a minimum.

        Conjunctions and □ are unfolded into one constraint per operand and sample (the
        exact epigraph of a min); predicates are exact (``tube``: in squared form,
        ``(ρ − bound)² ≥ ‖p − P(σ)‖²`` with ``ρ − bound ≥ 0``; norms elsewhere carry the
        smooth ε of :class:`~stlmission.stl.Smoothing`); only what remains (∨, ◇, ¬, U,
        →) uses the sound smooth robustness, whose bias then stays local.
        """
        from stlmission.stl import (
            Always,
            And,
            InBox,
            Tube,
            interval_samples,
            smooth_robustness_signal,
        )
        from stlmission.stl.smooth import path_offset_expr

        self._symbolic()
        bound = self.r if bound is None else bound
        if isinstance(formula, InBox):
            box = self._env.box(formula.box)
            self._in_box(self.S[formula.drone], np.array([index]), box.lo, box.hi, bound)
            return
        if isinstance(formula, Tube):
            row = self.S[formula.drone][index, :]
            offset = path_offset_expr(row, self._env.path(formula.path))
            slack = formula.radius - bound
            self.model.at_least(slack, 0.0)
            self.model.at_least(slack * slack - self.ca.sumsqr(offset), 0.0)
            return
        if isinstance(formula, And):
            for child in formula.operands:
                self._require(child, index, bound)
            return
        if isinstance(formula, Always):
            lo, hi = interval_samples(formula.interval, self.dt)
            for offset in range(lo, hi + 1):
                self._require(formula.child, index + offset, bound)
            return
        if formula not in self._signals:
            self._signals[formula] = smooth_robustness_signal(
                formula, self._trace, self._env, self._smoothing
            )
        self.model.at_least(self._signals[formula][index], bound)

    # ------------------------------------------------------------ pruned safety terms
    def fine_rows(self, name: str, indices: Sequence[int]) -> Any:
        """Positions of drone ``name`` at fine-grid ``indices``, linear in its waypoints."""
        ca = self.ca
        ap, av = (m[list(indices)] for m in self.fine_maps)
        return ca.DM(ap) @ self.P[name] + ca.DM(av) @ self.V[name]

    def fine_positions(self, trajectories: Mapping[str, Waypoints]) -> dict[str, FloatArray]:
        return {name: w.evaluate(self.fine_times).p for name, w in trajectories.items()}

    def select_faces(
        self, terms: set[tuple[str, int, int]], reference: Mapping[str, FloatArray]
    ) -> int:
        """Choose, for each (drone, obstacle index, fine sample) term, the face to clear.

        ``out_box`` is a maximum over the box's six faces, i.e. a disjunction "outside
        across some face". Each term keeps the face on which its ``reference`` sample
        (the initial guess, or the previous round's solution) lies furthest out, and
        constrains that face alone: a linear constraint that implies the exact one (the
        maximum is at least any of its terms), as fixing the binaries of a big-M MILP
        would. Re-selecting from a solution keeps that solution feasible (its chosen
        face can only be replaced by one it clears by more), so robustness never drops
        from round to round. Returns how many faces changed.
        """
        obstacles = self.problem.scene.obstacles
        by_key: dict[tuple[str, int], list[int]] = {}
        for name, o, i in terms:
            by_key.setdefault((name, o), []).append(i)
        changed = 0
        for (name, o), samples in by_key.items():
            box = obstacles[o]
            faces = _box_faces(reference[name][samples], np.asarray(box.lo), np.asarray(box.hi))
            for i, face in zip(samples, np.argmax(faces, axis=1)):
                if self.obstacle_faces.get((name, o, i)) != int(face):
                    changed += 1
                    self.obstacle_faces[(name, o, i)] = int(face)
        return changed

    def _obstacle_constraints(self) -> tuple[Any, FloatArray]:
        """The chosen-face constraints ``face(p) - r >= 0``, grouped for vectorisation."""
        ca = self.ca
        groups: dict[tuple[str, int, int], list[int]] = {}
        for (name, o, i), face in sorted(self.obstacle_faces.items()):
            groups.setdefault((name, o, face), []).append(i)
        rows = []
        for (name, o, face), samples in groups.items():
            box = self.problem.scene.obstacles[o]
            j = face % 3
            coordinate = self.fine_rows(name, samples)[:, j]
            # faces 0..2: below the box (lo_j - p_j), 3..5: above it (p_j - hi_j).
            rows.append((box.lo[j] - coordinate) if face < 3 else (coordinate - box.hi[j]))
        if not rows:
            return ca.SX(0, 1), np.zeros(0)
        g = ca.vertcat(*rows) - self.r
        return g, np.zeros(g.numel())

    @property
    def obstacle_terms(self) -> set[tuple[str, int, int]]:
        return set(self.obstacle_faces)

    def add_separation_terms(self, terms: set[tuple[str, str, int]]) -> int:
        ca = self.ca
        new = sorted(terms - self.separation_terms)
        gamma = self.mission.safety.separation_m
        by_pair: dict[tuple[str, str], list[int]] = {}
        for a, b, i in new:
            by_pair.setdefault((a, b), []).append(i)
        for (a, b), samples in by_pair.items():
            diff = self.fine_rows(a, samples) - self.fine_rows(b, samples)
            self.model.at_least(ca.sqrt(ca.sum2(diff**2) + 1e-9) - gamma, self.r)
        self.separation_terms |= set(new)
        return len(new)

    # ---------------------------------------------------------------------- solving
    def out_of_time(self) -> bool:
        return self.deadline is not None and time.perf_counter() >= self.deadline

    def set_initial(self, trajectories: Mapping[str, Waypoints], r0: float) -> None:
        x0 = np.zeros(self.model.x.numel())
        for name in self.names:
            x0[self.model.offsets(self.P[name])] = trajectories[name].positions.flatten("F")
            x0[self.model.offsets(self.V[name])] = trajectories[name].velocities.flatten("F")
        x0[self.model.offsets(self.r)] = r0
        self.x0 = x0

    def solve(self) -> tuple[dict[str, Waypoints], SolverStats, float]:
        ca, model = self.ca, self.model
        mu = self.settings.regularisation
        objective = -self.r + mu * ca.sum1(ca.vertcat(*self.effort)) / len(self.names)
        options: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.settings.max_iterations,
            "ipopt.tol": self.settings.tolerance,
            "ipopt.linear_solver": "mumps",
            "ipopt.hessian_approximation": self.settings.hessian,
            "ipopt.mu_strategy": "adaptive",
        }
        if self.deadline is not None:
            options["ipopt.max_wall_time"] = max(1e-3, self.deadline - time.perf_counter())
        x = model.x
        obstacle_g, obstacle_lb = self._obstacle_constraints()
        g = ca.vertcat(model.g, obstacle_g)
        bounds = model.bounds()
        bounds["lbg"] = np.concatenate([bounds["lbg"], obstacle_lb])
        bounds["ubg"] = np.concatenate([bounds["ubg"], np.full(obstacle_lb.size, np.inf)])
        if self.progress is not None:
            options["iteration_callback"] = _progress_callback(
                x.numel(), g.numel(), model.offsets(self.r).start, self.progress
            )
        solver = ca.nlpsol("refine", "ipopt", {"x": x, "f": objective, "g": g}, options)
        result = solver(x0=self.x0, **bounds)
        stats = solver.stats()
        values = np.asarray(result["x"], dtype=float).ravel()
        trajectories = {
            name: Waypoints(
                self.T,
                self.problem.start_time_s,
                values[model.offsets(self.P[name])].reshape(3, -1).T,
                values[model.offsets(self.V[name])].reshape(3, -1).T,
            )
            for name in self.names
        }
        solver_stats = SolverStats(
            name="ipopt",
            status=str(stats.get("return_status", "unknown")),
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", 0)),
            objective=float(result["f"]),
        )
        return trajectories, solver_stats, float(values[model.offsets(self.r)][0])


def _progress_callback(nx: int, ng: int, r_index: int, report: Progress) -> Any:
    """An IPOPT iteration callback that reports the robustness variable every 25 iterations.

    The class is defined here so that casadi is imported only when refinement runs.
    """
    import casadi as ca

    class IpoptProgress(ca.Callback):
        def __init__(self) -> None:
            ca.Callback.__init__(self)
            self.iteration = 0
            self.construct("progress", {})

        def get_n_in(self) -> int:
            return int(ca.nlpsol_n_out())

        def get_n_out(self) -> int:
            return 1

        def get_name_in(self, i: int) -> str:
            return str(ca.nlpsol_out(i))

        def get_name_out(self, i: int) -> str:
            return "ret"

        def get_sparsity_in(self, i: int) -> Any:
            sizes = {"f": 1, "x": nx, "lam_x": nx, "g": ng, "lam_g": ng}
            name = str(ca.nlpsol_out(i))
            return ca.Sparsity.dense(sizes[name]) if name in sizes else ca.Sparsity(0, 0)

        def eval(self, arg: Any) -> Any:
            if self.iteration % 25 == 0:
                report(f"  ipopt iteration {self.iteration}: r = {float(arg[0][r_index]):.4g}")
            self.iteration += 1
            return [0]

    return IpoptProgress()


def _active_terms(
    points: Mapping[str, FloatArray], scene: Scene, below: float, stride: int = 1
) -> tuple[set[tuple[str, int, int]], set[tuple[str, str, int]]]:
    """Obstacle and separation terms whose exact value is below ``below``.

    ``points`` are positions on a grid ``stride`` fine samples apart; the terms name
    fine-grid indices.
    """
    obstacle: set[tuple[str, int, int]] = set()
    for name, p in points.items():
        if not scene.obstacles:
            break
        rows, cols = np.nonzero(_obstacle_values(p, scene) < below)
        obstacle |= {(name, int(o), int(i) * stride) for i, o in zip(rows, cols)}
    separation: set[tuple[str, str, int]] = set()
    names = list(points)
    gamma = scene.mission.safety.separation_m
    for x, a in enumerate(names):
        for b in names[x + 1 :]:
            gap = np.linalg.norm(points[a] - points[b], axis=1) - gamma
            separation |= {(a, b, int(i) * stride) for i in np.flatnonzero(gap < below)}
    return obstacle, separation


def _obstacle_values(points: FloatArray, scene: Scene) -> FloatArray:
    """Exact out_box robustness of each sample for each obstacle, shape (n, n_obstacles)."""
    values = np.empty((points.shape[0], len(scene.obstacles)))
    for o, box in enumerate(scene.obstacles):
        values[:, o] = _box_faces(points, np.asarray(box.lo), np.asarray(box.hi)).max(axis=1)
    return values


def _widen(terms: set[Any], n_samples: int, width: int) -> set[Any]:
    """Add each term's neighbouring samples: the solution moves between rounds."""
    out = set()
    for term in terms:
        *key, i = term
        for j in range(max(0, i - width), min(n_samples, i + width + 1)):
            out.add((*key, j))
    return out


def default_prune_distance(scene: Scene) -> float:
    ws = scene.mission.workspace
    diagonal = math.dist(ws.lo, ws.hi)
    return max(0.1 * diagonal, 5.0 * scene.mission.safety.separation_m)


def refine(
    problem: RefineProblem,
    settings: RefineSettings | None = None,
    progress: Progress | None = None,
) -> Plan:
    """Optimise the trajectories of ``problem`` and certify them on the full formula.

    Returns a :class:`~stlmission.plan.Plan` whether or not it satisfies the spec; its
    ``satisfied`` flag and ``reason`` say which.
    """
    settings = settings or RefineSettings(
        max_iterations=problem.scene.mission.solver.max_iterations,
        smoothing=problem.scene.mission.solver.smoothing,
    )
    started = time.perf_counter()
    scene = problem.scene
    mission = scene.mission
    spec = build_spec(scene, problem.start_time_s)
    dt = mission.solver.sample_period_s
    guesses = dict(problem.guesses)
    initial = _certify(spec, guesses, dt)
    built = time.perf_counter()
    nlp = _FixedNLP(problem, settings, progress)
    prune = settings.prune_distance_m or default_prune_distance(scene)
    coarse = {name: w.sample(dt).p for name, w in guesses.items()}
    obstacle, separation = _active_terms(coarse, scene, prune, nlp.fine_ratio)
    nlp.select_faces(obstacle, nlp.fine_positions(guesses))
    nlp.add_separation_terms(separation)
    build_s = time.perf_counter() - built
    current, r_value = guesses, min(initial[0], 0.0)
    solver_stats: SolverStats | None = None
    total_iterations = 0
    n_fine = len(nlp.fine_times)
    previous_r = -np.inf
    if settings.time_limit_s is not None:
        nlp.deadline = started + settings.time_limit_s
    for round_index in range(settings.max_rounds):
        if round_index > 0 and nlp.out_of_time():
            break
        nlp.set_initial(current, r_value)
        if progress:
            progress(
                f"refine round {round_index + 1}: {len(nlp.obstacle_faces)} obstacle and "
                f"{len(nlp.separation_terms)} separation terms"
            )
        current, solver_stats, r_value = nlp.solve()
        total_iterations += solver_stats.iterations
        # The whole fine grid: what the NLP left out, and what dips between samples.
        fine = nlp.fine_positions(current)
        # Between samples a term may dip a little below r; only add the ones that dip by
        # more than a tenth of the margin, so rounds do not chase round-off.
        below = r_value - max(1e-6, 0.1 * abs(r_value))
        missing_obstacle, missing_separation = _active_terms(fine, scene, below)
        width = nlp.fine_ratio
        missing_obstacle = _widen(missing_obstacle - nlp.obstacle_terms, n_fine, width)
        missing_separation = _widen(missing_separation - nlp.separation_terms, n_fine, width)
        changed = nlp.select_faces(nlp.obstacle_terms | missing_obstacle, fine)
        # Another round only if terms were missing, or new faces may still raise r.
        stalled = r_value <= previous_r + 1e-6
        if not missing_obstacle and not missing_separation and (not changed or stalled):
            break
        previous_r = r_value
        nlp.add_separation_terms(missing_separation)
    assert solver_stats is not None
    solver_stats = SolverStats(
        solver_stats.name,
        solver_stats.status,
        solver_stats.success,
        total_iterations,
        solver_stats.objective,
    )
    robustness, reason = _certify(spec, current, dt)
    timed_out = nlp.out_of_time()
    satisfied = (
        solver_stats.success and robustness >= mission.robustness_threshold and not timed_out
    )
    if timed_out:
        reason = f"the time limit of {settings.time_limit_s:g} s ran out; this is the " + (
            f"solver's iterate at that time ({solver_stats.status})"
        )
    elif not solver_stats.success:
        reason = f"IPOPT did not converge ({solver_stats.status})" + (
            f"; {reason}" if reason else ""
        )
    elif robustness < mission.robustness_threshold and reason is None:
        reason = (
            f"robustness {robustness:.4g} is below the threshold {mission.robustness_threshold:g}"
        )
    drones = tuple(
        DronePlan(
            d.name,
            Limits(d.max_velocity_mps, d.max_acceleration_mps2),
            current[d.name],
        )
        for d in mission.fleet
        if d.name in current
    )
    return Plan(
        scene=scene,
        mode="fixed",
        formula=spec.formula.to_text(),
        regions=spec.environment,
        windows=problem.windows,
        drones=drones,
        sample_period_s=dt,
        robustness=robustness,
        threshold=mission.robustness_threshold,
        satisfied=satisfied,
        initial_robustness=initial[0],
        smooth_robustness=r_value,
        solver=solver_stats,
        reason=None if satisfied else reason,
        timings={"build_s": build_s, "total_s": time.perf_counter() - started},
    )


def _certify(
    spec: Any, trajectories: Mapping[str, Waypoints], dt: float
) -> tuple[float, str | None]:
    """Exact robustness of the full formula and, if below zero or the threshold, why."""
    from stlmission.stl import robustness

    trace = trace_of(dict(trajectories), dt)
    value = float(robustness(spec.formula, trace, spec.environment))
    values = evaluate_clauses(spec, trace)
    worst = min(values, key=lambda v: v.robustness)
    reason = None
    if worst.robustness < 0:
        who = f" ({worst.clause.drone})" if worst.clause.drone else ""
        reason = f"clause {worst.clause.name}{who} is violated: robustness {worst.robustness:.4g}"
    return value, reason


def problem_from_allocation(allocation: Any) -> RefineProblem:
    """The refinement problem seeded by an :class:`~stlmission.allocation.Allocation`."""
    windows = tuple(
        TaskWindow(v.task, v.kind, route.drone, v.start_s, v.end_s, v.reversed)
        for route in allocation.routes
        for v in route.visits
    )
    return RefineProblem(
        scene=allocation.scene,
        windows=windows,
        guesses={g.drone: g.waypoints for g in allocation.initial_guess},
        home_from_s={r.drone: r.return_s for r in allocation.routes},
    )
