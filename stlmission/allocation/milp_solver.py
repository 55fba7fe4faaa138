"""Solving the allocation MILP with HiGHS: through highspy (cuts added in place) or
through cvxpy (the model rebuilt every round)."""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from stlmission.allocation.milp_model import FloatArray, IntArray, MilpModel
from stlmission.allocation.quiet import silenced_solver_stdout

Backend = Literal["highspy", "cvxpy"]


class MilpSolver:
    """One MILP kept across lazy-cut rounds."""

    def __init__(self, model: MilpModel, backend: Backend) -> None:
        self.model = model
        self.backend = backend
        self.cut_rows: list[tuple[IntArray, FloatArray, float]] = []
        self.highs: Any = None
        self.node_limit = 2**31 - 1

    def add_cut(self, cols: IntArray, vals: FloatArray, lower: float) -> None:
        """Add the row ``vals @ x[cols] >= lower``."""
        self.cut_rows.append((cols, vals, lower))
        if self.highs is not None:
            import highspy

            self.highs.addRow(lower, highspy.kHighsInf, len(cols), cols.astype(np.int32), vals)

    def solve(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        """Return (status, x, objective, dual bound)."""
        if self.backend == "cvxpy":
            return self._solve_cvxpy(time_limit_s, start, gap)
        return self._solve_highspy(time_limit_s, start, gap)

    def _solve_highspy(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        import highspy

        m = self.model
        if self.highs is None:
            with silenced_solver_stdout():
                h = highspy.Highs()
            h.setOptionValue("output_flag", False)
            h.setOptionValue("random_seed", 0)
            lp = highspy.HighsLp()
            csc = m.matrix.tocsc()
            lp.num_col_ = csc.shape[1]
            lp.num_row_ = csc.shape[0]
            lp.col_cost_ = m.c
            lp.col_lower_ = np.zeros(len(m.c))
            lp.col_upper_ = np.where(np.isfinite(m.col_hi), m.col_hi, highspy.kHighsInf)
            lp.row_lower_ = np.where(np.isfinite(m.row_lo), m.row_lo, -highspy.kHighsInf)
            lp.row_upper_ = np.where(np.isfinite(m.row_hi), m.row_hi, highspy.kHighsInf)
            lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
            lp.a_matrix_.start_ = csc.indptr.astype(np.int32)
            lp.a_matrix_.index_ = csc.indices.astype(np.int32)
            lp.a_matrix_.value_ = csc.data
            lp.integrality_ = [
                highspy.HighsVarType.kInteger if flag else highspy.HighsVarType.kContinuous
                for flag in m.integer
            ]
            h.passModel(lp)
            for cols, vals, lower in self.cut_rows:
                h.addRow(lower, highspy.kHighsInf, len(cols), cols.astype(np.int32), vals)
            self.highs = h
        h = self.highs
        h.setOptionValue("time_limit", max(float(time_limit_s), 0.01))
        h.setOptionValue("mip_rel_gap", gap)
        h.setOptionValue("mip_max_nodes", self.node_limit)
        if start is not None:
            sol = highspy.HighsSolution()
            sol.col_value = list(start)
            sol.value_valid = True
            h.setSolution(sol)
        with silenced_solver_stdout():
            h.run()
        status = h.modelStatusToString(h.getModelStatus())
        info = h.getInfo()
        solution = h.getSolution()
        has_x = info.primal_solution_status >= 2 or status == "Optimal"
        x = np.asarray(solution.col_value, dtype=float) if has_x else None
        bound = float(info.mip_dual_bound)
        return _status_name(status), x, float(info.objective_function_value), bound

    def _solve_cvxpy(
        self, time_limit_s: float, start: FloatArray | None, gap: float
    ) -> tuple[str, FloatArray | None, float, float]:
        import cvxpy as cp
        from scipy.sparse import csr_matrix, vstack

        m = self.model
        A = m.matrix
        lo, hi = m.row_lo, m.row_hi
        if self.cut_rows:
            extra = csr_matrix(
                (
                    np.concatenate([v for _, v, _ in self.cut_rows]),
                    (
                        np.concatenate(
                            [np.full(len(c), k) for k, (c, _, _) in enumerate(self.cut_rows)]
                        ),
                        np.concatenate([c for c, _, _ in self.cut_rows]),
                    ),
                ),
                shape=(len(self.cut_rows), A.shape[1]),
            )
            A = vstack([A, extra]).tocsr()
            lo = np.concatenate([lo, [r for _, _, r in self.cut_rows]])
            hi = np.concatenate([hi, np.inf * np.ones(len(self.cut_rows))])
        nz = m.n_arc_vars
        z = cp.Variable(nz, boolean=True)
        parts = [z]
        extra_var = None
        if len(m.c) > nz:
            extra_var = cp.Variable(len(m.c) - nz, nonneg=True)
            parts.append(extra_var)
        x = cp.hstack(parts) if len(parts) > 1 else z
        eq = np.isfinite(lo) & np.isfinite(hi) & (lo == hi)
        up = np.isfinite(hi) & ~eq
        down = np.isfinite(lo) & ~eq
        cons = []
        if eq.any():
            cons.append(A[eq] @ x == lo[eq])
        if up.any():
            cons.append(A[up] @ x <= hi[up])
        if down.any():
            cons.append(A[down] @ x >= lo[down])
        prob = cp.Problem(cp.Minimize(m.c @ x), cons)
        with silenced_solver_stdout():
            prob.solve(
                solver=cp.HIGHS,
                time_limit=max(float(time_limit_s), 0.01),
                mip_rel_gap=gap,
                mip_max_nodes=self.node_limit,
                random_seed=0,
            )
        stats = prob.solver_stats.extra_stats
        status = {
            "optimal": "optimal",
            "infeasible": "infeasible",
            "user_limit": "time_limit",
            "optimal_inaccurate": "time_limit",
        }.get(prob.status, prob.status)
        if z.value is None:
            return status, None, math.nan, -math.inf
        values = [np.asarray(z.value, dtype=float)]
        if extra_var is not None:
            values.append(np.atleast_1d(np.asarray(extra_var.value, dtype=float)))
        bound = float(getattr(stats, "mip_dual_bound", prob.value))
        return status, np.concatenate(values), float(prob.value), bound


def _status_name(highs_status: str) -> str:
    return {
        "Optimal": "optimal",
        "Infeasible": "infeasible",
        "Time limit reached": "time_limit",
        "Solution limit reached": "node_limit",
        "Primal infeasible or unbounded": "infeasible",
    }.get(highs_status, highs_status.lower().replace(" ", "_"))
