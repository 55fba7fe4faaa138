"""The epigraph NLP of the fixed-allocation formula (transcription, clauses, solving)."""

from __future__ import annotations

import math
import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.maths.dynamics import Grid, Waypoints, sampling_matrices
from stlmission.maths.stl import (
    Always,
    And,
    InBox,
    Smoothing,
    SymbolicTrace,
    Tube,
    interval_samples,
    smooth_robustness_signal,
)
from stlmission.model.labels import ClauseKind
from stlmission.model.plan import SolverStats
from stlmission.refinement.groups import (
    RowGroup,
    group_functions,
    objective_function,
    solver_functions,
)
from stlmission.refinement.ipopt import WARM_START_OPTIONS, _progress_callback, report_build
from stlmission.refinement.model import _SXModel
from stlmission.refinement.primitive import Effort, effort_hessian, primitive_rows
from stlmission.refinement.problem import Progress, RefineProblem, RefineSettings, StartState
from stlmission.refinement.safety import _box_faces, _workspace_terms
from stlmission.refinement.tubes import _TubeRow, _TubeRows
from stlmission.spec import MissionSpec, fixed_spec

FloatArray = NDArray[np.float64]


class _FixedNLP(_TubeRows):
    """The epigraph NLP of the fixed-allocation formula, built in CasADi SX.

    One IPOPT solver serves every active-set round while no rows are added: obstacle
    faces and tube windows are NLP parameters and constraint bounds. Rows added by a
    round (separation and obstacle terms) form a new row group at the end of ``g``
    (:attr:`groups`, :mod:`~stlmission.refinement.groups`): a rebuilt solver
    differentiates only those rows and keeps the derivative Functions of the others,
    and the parameter vector and bounds follow the same order. ``spec`` is the
    problem's :func:`~stlmission.spec.fixed_spec` (built here if not given); its task,
    home and user clauses are compiled by :meth:`_require`.
    """

    def __init__(
        self,
        problem: RefineProblem,
        settings: RefineSettings,
        progress: Progress | None,
        spec: MissionSpec | None = None,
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
        self.grid = self.mission.solver.grid
        self.T = self.grid.segment_time_s
        self.per_segment = self.grid.per_segment
        self.dt = self.grid.period_s
        first = next(iter(problem.guesses.values()))
        self.segments = first.segments
        self.times = self.grid.times(problem.start_time_s, self.segments)
        maps = sampling_matrices(self.grid, self.segments)
        self.Ap, self.Av, self.Bp, self.Bv = (ca.DM(m) for m in maps)
        # The fine grid of the safety terms; every sample is on it (``fine_ratio`` apart).
        wanted = math.ceil(self.T * settings.check_rate_hz - 1e-9)
        self.fine_ratio = max(1, math.ceil(wanted / self.per_segment))
        fine = Grid(self.T, self.fine_ratio * self.per_segment)
        self.fine_times: FloatArray = fine.times(problem.start_time_s, self.segments)
        self.fine_maps = sampling_matrices(fine, self.segments)[:2]
        self.names = [d.name for d in self.mission.fleet if d.name in problem.guesses]
        self.model = _SXModel(ca)
        self.r = self.model.variable(1)
        self.P: dict[str, Any] = {}
        self.V: dict[str, Any] = {}
        self.S: dict[str, Any] = {}
        self.W: dict[str, Any] = {}
        self.effort: list[Effort] = []
        self.obstacle_faces: dict[tuple[str, int, int], int] = {}
        self.separation_terms: set[tuple[str, str, int]] = set()
        # Fine-grid maps as CSR: row slicing is what fine_rows does.
        self._fine_csr = tuple(m.tocsr() for m in self.fine_maps)
        #: Fine-grid positions of the drones that are not optimised.
        self._fixed_fine = self.fine_positions(problem.fixed)
        #: Sample positions the tube windows are first centred on (the initial guess).
        self.reference = {
            name: problem.guesses[name].evaluate(np.asarray(self.times, dtype=float)).p
            for name in self.names
        }
        self.tubes: list[_TubeRow] = []
        #: Clause name → the blocks of ``model._g`` its box rows fill (task and home
        #: clauses; a scan's tube rows are in :attr:`tubes`).
        self.clause_rows: dict[str, range] = {}
        self._tube_g: Any = None
        self._tube_p: Any = None
        self._tube_groups: list[list[int]] = []
        self._window_cache: dict[tuple[str, int, int], tuple[FloatArray, float, float]] = {}
        #: The spec with the allocation fixed into it: the source of the task, home and
        #: user-clause rows (the clauses refine certifies), the task weights and the
        #: regions of predicates.
        self.fixed = (
            spec
            if spec is not None
            else fixed_spec(scene, problem.windows, problem.home_from_s, problem.start_time_s)
        )
        #: The fixed spec's separation clauses, {pair: bound}: what the separation
        #: rows and their pruning are built from.
        self.separations = self.fixed.separations()
        # Obstacle rows in the order they were added: (terms, face parameters, rows).
        self._obstacle_blocks: list[tuple[list[tuple[str, int, int]], Any, Any]] = []
        self._solver: Any = None
        #: The rows of ``g`` in solver order: one group per build that added rows.
        self.groups: list[RowGroup] = []
        self._objective: Any = None
        #: The last solver's ``grad_f``, ``jac_g`` (and ``hess_lag``) Functions.
        self._derivatives: dict[str, Any] = {}
        self._warm: dict[str, FloatArray] | None = None
        #: How many nlpsol objects were built (one per change of structure).
        self.builds = 0
        for name in self.names:
            self._drone(name)
        #: Workspace terms ``(drone, face, sample)`` in the NLP (:meth:`add_workspace_terms`).
        #: Every wall at every sample, not pruned as the other safety terms: without the
        #: far walls IPOPT's iterates may leave the workspace within a round, and on the
        #: IEA 15-MW yawed 75° (scripts/scan_acceptance.py) refine then took minutes
        #: instead of 13 s. The rows are linear, so they add nothing to the Hessian.
        self.workspace_terms: set[tuple[str, int, int]] = set()
        ws = self.mission.workspace
        self.add_workspace_terms(_workspace_terms(self.reference, ws.lo, ws.hi, math.inf))
        self._tasks()
        self._home()
        self._endurance()
        self._extra_clauses()

    # ------------------------------------------------------------------ construction
    def _drone(self, name: str) -> None:
        model = self.model
        drone = self.mission.drone(name)
        N, T = self.segments, self.T
        vmax = drone.limits.velocity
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
        tail = self.problem.tails.get(name)
        if tail is not None:  # kept from the tail's start on (RefineProblem.tails)
            first = round((tail.start_time_s - self.problem.start_time_s) / T)
            for k in range(first, N + 1):
                model.fix(P, k, tail.positions[k - first])
                model.fix(V, k, tail.velocities[k - first])
        self.effort.append(primitive_rows(model, P, V, T, drone.limits.acceleration))
        S = self.Ap @ P + self.Av @ V
        W = self.Bp @ P + self.Bv @ V
        self.P[name], self.V[name], self.S[name], self.W[name] = P, V, S, W

    def _in_box(self, S: Any, idx: NDArray[np.int64], lo: Any, hi: Any, bound: Any = None) -> None:
        if idx.size == 0:
            return
        rows = S[idx.tolist(), :]
        for j in range(3):
            self.model.at_least(rows[:, j] - lo[j], self.r if bound is None else bound)
            self.model.at_least(hi[j] - rows[:, j], self.r if bound is None else bound)

    def _task_weights(self) -> dict[str, float]:
        """Each task's weight over the mean weight of all top-level clauses.

        Weighted STL (see :mod:`stlmission.maths.stl.weights`) scales a positive robustness by
        1/w̄ inside a conjunction, so requiring ``ρ/w̄ >= r`` means ``ρ >= w̄·r``: a
        heavier task must be satisfied with a larger margin. (For r < 0 the weighted
        semantics would be ``ρ >= r/w̄``; we keep the linear form, which only matters
        for plans that fail anyway, and the certificate uses the exact semantics.)
        """
        weights = {c.name: c.weight for c in self.fixed.clauses}
        mean = sum(weights.values()) / len(weights)
        return {name: w / mean for name, w in weights.items()}

    def _margin(self, clause: str) -> float:
        """The extra margin δ_c (m) clause ``clause`` must keep above r
        (:attr:`RefineSettings.clause_margins_m`): the rows read ρ_c >= r + δ_c."""
        return dict(self.settings.clause_margins_m).get(clause, 0.0)

    def _tasks(self) -> None:
        """The rows of each allocated task clause of the fixed spec, in window order.

        A task whose drone is not optimised here (:attr:`RefineProblem.fixed`) adds none.
        """
        clauses = {c.name: c for c in self.fixed.clauses if c.kind.is_task}
        weights = self._task_weights()
        for w in self.problem.windows:
            if w.drone not in self.S:
                continue
            start = len(self.model._g)
            bound = self.r * weights.get(w.task, 1.0) + self._margin(w.task)
            self._require(clauses[w.task].formula, 0, bound)
            self.clause_rows[w.task] = range(start, len(self.model._g))

    def _home(self) -> None:
        """The rows of each optimised drone's home clause of the fixed spec."""
        homes = {c.drone: c for c in self.fixed.clauses if c.kind is ClauseKind.HOME}
        for name in self.names:
            start = len(self.model._g)
            self._require(homes[name].formula, 0, self.r + self._margin(homes[name].name))
            self.clause_rows[homes[name].name] = range(start, len(self.model._g))

    def _endurance(self) -> None:
        """The rows of each optimised drone's endurance clause (home for good from its
        deadline: linear, like the home clause)."""
        for clause in self.fixed.clauses:
            if clause.kind is ClauseKind.ENDURANCE and clause.drone in self.S:
                start = len(self.model._g)
                self._require(clause.formula, 0, self.r + self._margin(clause.name))
                self.clause_rows[clause.name] = range(start, len(self.model._g))

    def _extra_clauses(self) -> None:
        """The rows of the user clauses (``extra_clauses``), as the spec parsed them."""
        for clause in self.fixed.clauses:
            if clause.kind is ClauseKind.EXTRA:
                self._require(clause.formula, 0, self.r + self._margin(clause.name))

    def _symbolic(self) -> None:
        """The environment and symbolic trace that _require compiles predicates on."""
        if hasattr(self, "_env"):
            return

        self._env = self.fixed.environment
        self._trace = SymbolicTrace(self.dt, positions=self.S, velocities=self.W)
        self._smoothing = Smoothing(k=self.settings.smoothing, mode="sound")
        self._signals: dict[Any, Any] = {}

    def _require(self, formula: Any, index: int, bound: Any = None) -> None:
        """Constrain ``bound <= ρ(formula, t_index)`` (``bound`` = r by default), exactly
        where the formula is a minimum.

        Conjunctions and □ are unfolded into one constraint per operand and sample (the
        exact epigraph of a min); predicates are exact (``tube``: see :meth:`_tube`;
        norms elsewhere carry the
        smooth ε of :class:`~stlmission.maths.stl.Smoothing`); only what remains (∨, ◇, ¬, U,
        →) uses the sound smooth robustness, whose bias then stays local.
        """
        self._symbolic()
        bound = self.r if bound is None else bound
        if isinstance(formula, InBox):
            box = self._env.box(formula.box)
            self._in_box(self.S[formula.drone], np.array([index]), box.lo, box.hi, bound)
            return
        if isinstance(formula, Tube):
            self._tube(formula, index, bound)
            return
        if isinstance(formula, And):
            for child in formula.operands:
                self._require(child, index, bound)
            return
        if isinstance(formula, Always):
            lo, hi = interval_samples(formula.interval, self.dt)
            if isinstance(formula.child, InBox):
                # One block per axis and side over the window's samples (those on the
                # grid), not one row-building call per sample.
                box = self._env.box(formula.child.box)
                last = min(index + hi, len(self.times) - 1)
                samples = np.arange(index + lo, last + 1)
                self._in_box(self.S[formula.child.drone], samples, box.lo, box.hi, bound)
                return
            for offset in range(lo, hi + 1):
                self._require(formula.child, index + offset, bound)
            return
        if formula not in self._signals:
            self._signals[formula] = smooth_robustness_signal(
                formula, self._trace, self._env, self._smoothing
            )
        self.model.at_least(self._signals[formula][index], bound, nonlinear=True)

    # ------------------------------------------------------------ pruned safety terms
    def fine_rows(self, name: str, indices: Sequence[int]) -> Any:
        """Positions of drone ``name`` at fine-grid ``indices``, linear in its waypoints."""
        ca = self.ca
        ap, av = (m[list(indices)] for m in self._fine_csr)
        return ca.DM(ap) @ self.P[name] + ca.DM(av) @ self.V[name]

    def sample_positions(self, trajectories: Mapping[str, Waypoints]) -> dict[str, FloatArray]:
        """Positions on the NLP's sample grid, from each trajectory's own start and span."""
        grid = self.grid
        return {
            n: w.evaluate(grid.times(w.start_time_s, w.segments)).p for n, w in trajectories.items()
        }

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

    def _add_obstacle_blocks(self) -> None:
        """Add the chosen-face rows ``c·p − r >= b`` of the terms without rows yet.

        A face is a signed axis c (faces 0..2: below the box, ``−p_j >= −lo_j``; 3..5:
        above it, ``p_j >= hi_j``), held in parameters so that re-selecting faces only
        changes parameter values and bounds. Terms are added as blocks (one per drone),
        in the order they arrive, so the rows of earlier rounds keep their place.
        """
        ca = self.ca
        known = {t for terms, _, _ in self._obstacle_blocks for t in terms}
        new = sorted(set(self.obstacle_faces) - known)
        by_drone: dict[str, list[tuple[str, int, int]]] = {}
        for term in new:
            by_drone.setdefault(term[0], []).append(term)
        for name, terms in by_drone.items():
            c = ca.SX.sym(f"face{len(self._obstacle_blocks)}", len(terms), 3)
            rows = self.fine_rows(name, [i for _, _, i in terms])
            self._obstacle_blocks.append((terms, c, ca.sum2(c * rows) - self.r))

    def _obstacle_values(self, blocks: range) -> tuple[FloatArray, FloatArray]:
        """Lower bounds ``b`` and face parameter values ``c`` of a range of obstacle
        blocks, for the faces chosen now."""
        obstacles = self.problem.scene.obstacles
        lower, values = [], [np.zeros(0)]
        for terms, _, _ in self._obstacle_blocks[blocks.start : blocks.stop]:
            c = np.zeros((len(terms), 3))
            for k, (name, o, i) in enumerate(terms):
                face = self.obstacle_faces[(name, o, i)]
                j = face % 3
                c[k, j] = -1.0 if face < 3 else 1.0
                lower.append(-obstacles[o].lo[j] if face < 3 else obstacles[o].hi[j])
            values.append(c.flatten("F"))
        return np.array(lower, dtype=float), np.concatenate(values)

    @property
    def obstacle_terms(self) -> set[tuple[str, int, int]]:
        return set(self.obstacle_faces)

    def _separation_rows(self, name: str, indices: Sequence[int]) -> Any:
        """Positions of ``name`` at fine ``indices``: variables, or constants for a
        fixed drone (:attr:`RefineProblem.fixed`)."""
        if name in self.P:
            return self.fine_rows(name, indices)
        return self.ca.DM(self._fixed_fine[name][list(indices)])

    def add_separation_terms(self, terms: set[tuple[str, str, int]]) -> int:
        """Add the rows ``‖p_a − p_b‖ − r_ab >= r`` of the (a, b, fine sample) ``terms``
        not in the NLP yet, one block per pair; ``r_ab`` is the bound of the pair's
        separation clause of the fixed spec (:attr:`separations`). Returns how many."""
        ca = self.ca
        new = sorted(terms - self.separation_terms)
        by_pair: dict[tuple[str, str], list[int]] = {}
        for a, b, i in new:
            by_pair.setdefault((a, b), []).append(i)
        for (a, b), samples in by_pair.items():
            diff = self._separation_rows(a, samples) - self._separation_rows(b, samples)
            distance = ca.sqrt(ca.sum2(diff**2) + 1e-9)
            bound = self.separations[frozenset((a, b))]
            self.model.at_least(distance - bound, self.r, nonlinear=True)
        self.separation_terms |= set(new)
        return len(new)

    def add_workspace_terms(self, terms: set[tuple[str, int, int]]) -> int:
        """Add the rows ``r <= p_j − lo_j`` (faces 0..2) or ``r <= hi_j − p_j`` (3..5) of
        ``terms`` not in the NLP yet, one block per drone and face; returns how many.

        The NLP holds all of them (see ``workspace_terms``).
        """
        new = sorted(terms - self.workspace_terms)
        ws = self.mission.workspace
        by_face: dict[tuple[str, int], list[int]] = {}
        for name, face, i in new:
            by_face.setdefault((name, face), []).append(i)
        for (name, face), samples in by_face.items():
            j = face % 3
            rows = self.S[name][samples, j]
            self.model.at_least(rows - ws.lo[j] if face < 3 else ws.hi[j] - rows, self.r)
        self.workspace_terms |= set(new)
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

    def _build(self) -> None:
        """Build the IPOPT solver for the current rows, unless the last one still fits.

        Faces and tube windows are parameters and bounds, so only new safety terms (new
        rows) need a new solver. The rows added since the last build become a new
        :class:`~stlmission.refinement.groups.RowGroup` at the end of ``g``, the only rows
        differentiated (CasADi's Jacobian and Hessian, the costly step); the solver's
        derivative functions call the groups' (:func:`.groups.solver_functions`). The
        new rows' multipliers start at zero.
        """
        ca, model = self.ca, self.model
        group = self._new_group()
        if group is None and self._solver is not None:
            return
        if group is not None:
            self.groups.append(group)
        if self._objective is None:
            self._objective = objective_function(model.x, self._objective_expr())
        nx, ng = model.x.numel(), sum(g.rows for g in self.groups)
        options: dict[str, Any] = {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": self.settings.max_iterations,
            "ipopt.tol": self.settings.tolerance,
            "ipopt.linear_solver": "mumps",
            # QAMD ordering and no iterative refinement unless a solve's residual asks for
            # it: the same iterates, less IPOPT time (docs/decisions/refine-nlp-build.md).
            "ipopt.mumps_pivot_order": 6,
            "ipopt.min_refinement_steps": 0,
            "ipopt.hessian_approximation": self.settings.hessian,
            "ipopt.mu_strategy": "adaptive",
        }
        options.update(WARM_START_OPTIONS)
        if self.deadline is not None:
            options["ipopt.max_wall_time"] = max(1e-3, self.deadline - time.perf_counter())
        self._callback = None
        if self.progress is not None or self.deadline is not None:
            self._callback = _progress_callback(
                nx, ng, model.offsets(self.r).start, self.progress, self.deadline
            )
            options["iteration_callback"] = self._callback
        nlp, self._derivatives = solver_functions(nx, self._objective, self.groups)
        options.update(self._derivatives)
        options.update({"calc_lam_p": False, "no_nlp_grad": True})
        self._solver = ca.nlpsol("refine", "ipopt", nlp, options)
        report_build(nlp, self._derivatives)
        if self._warm is not None:
            lam = self._warm["lam_g0"]
            self._warm["lam_g0"] = np.concatenate([lam, np.zeros(ng - lam.size)])
        self.builds += 1

    def _new_group(self) -> RowGroup | None:
        """The rows added since the last group (every row at the first build) as a new
        group with its derivative Functions, or ``None`` if there are none.

        A group holds new model blocks (e.g. separation rows), then the tube rows (first
        group only: they are all built with the NLP), then new obstacle blocks.
        """
        self._add_obstacle_blocks()
        last = self.groups[-1] if self.groups else None
        blocks = range(last.model.stop if last else 0, len(self.model._g))
        obstacles = range(last.obstacles.stop if last else 0, len(self._obstacle_blocks))
        if last is not None and not blocks and not obstacles:
            return None
        g, p, nonlinear = self._group_expressions(blocks, last is None, obstacles)
        exact = self.settings.hessian == "exact"
        objective = None
        if last is None and exact:  # the objective's Hessian joins the first group's
            scale = self._effort_scale()
            objective = (self._objective_expr(), effort_hessian(self.model, self.effort, scale))
        name = f"rows{len(self.groups)}"
        functions = group_functions(self.model.x, p, g, nonlinear, exact, name, objective)
        return RowGroup(blocks, last is None, obstacles, g.numel(), p.numel(), *functions)

    def _group_expressions(
        self, blocks: range, tubes: bool, obstacles: range
    ) -> tuple[Any, Any, NDArray[np.int64]]:
        """A group's rows ``g`` (model ``blocks``, the tube rows if ``tubes``, obstacle
        blocks), parameters ``p`` and the indices of its rows that are not affine in
        ``x`` (the model's blocks marked so, and every tube row)."""
        ca, model = self.ca, self.model
        rows = [model.rows(blocks)]
        params = [ca.SX(0, 1)]
        nonlinear = [model.nonlinear_rows(blocks)]
        if tubes:
            tube_g, tube_p, _, _, _ = self._tube_rows()
            nonlinear.append(rows[0].numel() + np.arange(tube_g.numel()))
            rows.append(tube_g)
            params.append(tube_p)
        for _, c, block in self._obstacle_blocks[obstacles.start : obstacles.stop]:
            rows.append(block)
            params.append(ca.vec(c))
        return ca.vertcat(*rows), ca.vertcat(*params), np.concatenate(nonlinear).astype(np.int64)

    def _objective_expr(self) -> Any:
        """``−r`` plus the effort regulariser (:meth:`_effort_scale` times the effort)."""
        effort = self.ca.sum1(self.ca.vertcat(*(e.expr for e in self.effort)))
        return -self.r + self._effort_scale() * effort

    def _expressions(self) -> tuple[Any, Any, Any, Any, NDArray[np.int64]]:
        """The built NLP as SX ``(x, p, objective, g, nonlinear)`` in the solver's row
        and parameter order, ``nonlinear`` indexing the rows of ``g`` not affine in ``x``:
        the reference the tests differentiate from scratch."""
        ca, parts, params, nonlinear, start = self.ca, [], [], [], 0
        for group in self.groups:
            g, p, rows = self._group_expressions(group.model, group.tubes, group.obstacles)
            parts.append(g)
            params.append(p)
            nonlinear.append(start + rows)
            start += group.rows
        g, p = ca.vertcat(*parts), ca.vertcat(*params)
        return self.model.x, p, self._objective_expr(), g, np.concatenate(nonlinear)

    def _bounds(self) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``lbg``, ``ubg`` and the parameter values for the current faces and windows,
        in the solver's order (group by group)."""
        _, _, tube_lb, tube_ub, tube_values = self._tube_rows()
        lower, upper, values = [], [], []
        for group in self.groups:
            lo, hi = self.model.row_bounds(group.model)
            lower.append(lo)
            upper.append(hi)
            if group.tubes:
                lower.append(tube_lb)
                upper.append(tube_ub)
                values.append(tube_values)
            obstacle_lb, obstacle_values = self._obstacle_values(group.obstacles)
            lower.append(obstacle_lb)
            upper.append(np.full(obstacle_lb.size, np.inf))
            values.append(obstacle_values)
        return np.concatenate(lower), np.concatenate(upper), np.concatenate(values)

    def _effort_scale(self) -> float:
        """The objective's weight of the summed effort: μ over the number of drones."""
        return self.settings.regularisation / len(self.names)

    def solve(self) -> tuple[dict[str, Waypoints], SolverStats, float]:
        """Solve from ``x0``; the solver is re-used while the rows stay the same."""
        model = self.model
        self._build()
        lbg, ubg, p_values = self._bounds()
        bounds = model.bounds()
        if self._callback is not None:
            self._callback.iteration = 0
        warm = self._warm or {}
        result = self._solver(
            x0=self.x0, p=p_values, lbx=bounds["lbx"], ubx=bounds["ubx"], lbg=lbg, ubg=ubg, **warm
        )
        self._warm = {
            "lam_x0": np.asarray(result["lam_x"], dtype=float).ravel(),
            "lam_g0": np.asarray(result["lam_g"], dtype=float).ravel(),
        }
        stats = self._solver.stats()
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
        status = str(stats.get("return_status", "unknown"))
        if status == "User_Requested_Stop" and self.out_of_time():
            status = "Maximum_WallTime_Exceeded"
        solver_stats = SolverStats(
            name="ipopt",
            status=status,
            success=bool(stats.get("success", False)),
            iterations=int(stats.get("iter_count", 0)),
            objective=float(result["f"]),
        )
        return trajectories, solver_stats, float(values[model.offsets(self.r)][0])
