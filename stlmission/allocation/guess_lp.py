r"""The initial-guess LP of :mod:`stlmission.allocation.guess`, passed to HiGHS directly.

The LP was first written in cvxpy; importing cvxpy (and the scipy.stats it pulls in) cost
about as much as the rest of the allocation stage. This module builds, with numpy only,
**the very model cvxpy's HiGHS interface passes** for that problem: the same columns, rows,
coefficients and bounds in the same order, so HiGHS (deterministic for a given model)
returns the same vertex bit for bit; a test compares the two models and solutions on the
shipped missions' LPs whenever cvxpy is installed. The LP is degenerate (an L1 objective
with flat pieces), so a model merely *equivalent* to cvxpy's could return another optimal
vertex and move every plan.

Columns, each block axis-major (index ``axis · len + k``), ``m = n - 1`` segments:

* ``t`` (3m): the epigraph of :math:`|\Delta|`;
* ``s`` (3n): the epigraph of :math:`|v|`;
* ``p`` (3n), ``v`` (3n): the waypoints.

Rows, in this order: the dynamics :math:`v_{k+1} - v_k - \tfrac{G}{T}\Delta_k = 0`
(3m equalities), then ``A x <= b``: :math:`\Delta - t`, :math:`-\Delta - t` (3m each),
:math:`v - s`, :math:`-v - s` (3n each), :math:`t \le \Delta_{max}` (3m),
:math:`-p \le -\underline P`, :math:`p \le \overline P`, :math:`-v \le -\underline V`,
:math:`v \le \overline V` (3n each). Every column is free.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.allocation.quiet import silenced_solver_stdout
from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import VELOCITY_GAIN

#: HiGHS's model statuses in cvxpy's words (the guess's error messages name them).
_STATUS = {
    "Infeasible": "infeasible",
    "Unbounded": "unbounded",
    "Primal infeasible or unbounded": "infeasible_or_unbounded",
    "Time limit reached": "user_limit",
}


@dataclass(frozen=True, eq=False)
class GuessLp:
    """The LP as HiGHS takes it: ``min c·x`` s.t. ``row_lo <= A x <= row_hi``, with the
    sparse ``A`` column-wise (``start``, ``index``, ``value``); ``n`` waypoints."""

    n: int
    c: FloatArray
    start: np.ndarray
    index: np.ndarray
    value: FloatArray
    row_lo: FloatArray
    row_hi: FloatArray

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, columns)."""
        return len(self.row_lo), len(self.c)


def build_guess_lp(
    segment_time_s: float,
    dmax: FloatArray,
    bounds: tuple[FloatArray, FloatArray, FloatArray, FloatArray],
) -> GuessLp:
    """The LP of :func:`stlmission.allocation.guess.bounded_trajectory`: ``bounds`` are
    the per-waypoint ``(P_lo, P_hi, V_lo, V_hi)``, each ``(n, 3)``, ``dmax`` the per-axis
    bound on :math:`|\\Delta|`."""
    import scipy.sparse as sp

    T = float(segment_time_s)
    P_lo, P_hi, V_lo, V_hi = (np.asarray(b, dtype=float) for b in bounds)
    n = P_lo.shape[0]
    m = n - 1
    gain = VELOCITY_GAIN / T
    # Column offsets of the blocks and the axis-major index of (axis, k) in each.
    t0, s0, p0, v0 = 0, 3 * m, 3 * m + 3 * n, 3 * m + 6 * n
    ncol = 3 * m + 9 * n
    axis_m = np.repeat(np.arange(3), m)  # per segment row, axis-major
    k_m = np.tile(np.arange(m), 3)
    seg = axis_m * m + k_m  # t index of each segment
    pk = p0 + axis_m * n + k_m  # p_k, p_{k+1}, v_k, v_{k+1} of each segment
    vk = v0 + axis_m * n + k_m
    ones_m = np.ones(3 * m)
    node = np.arange(3 * n)
    ones_n = np.ones(3 * n)
    rows: list[np.ndarray] = []
    cols: list[np.ndarray] = []
    vals: list[np.ndarray] = []
    count = 0

    def block(width: int, entries: list[tuple[np.ndarray, np.ndarray]]) -> None:
        nonlocal count
        r = count + np.arange(width)
        for col, val in entries:
            rows.append(r)
            cols.append(col)
            vals.append(val)
        count += width

    # v_{k+1} - v_k - G/T (p_{k+1} - p_k - T v_k) == 0
    block(
        3 * m,
        [
            (pk, gain * ones_m),
            (pk + 1, -gain * ones_m),
            (vk, (-1.0 + gain * T) * ones_m),
            (vk + 1, ones_m),
        ],
    )
    delta = [(pk, -ones_m), (pk + 1, ones_m), (vk, -T * ones_m)]
    block(3 * m, [(t0 + seg, -ones_m), *delta])  # Δ - t <= 0
    block(3 * m, [(t0 + seg, -ones_m), *[(c, -v) for c, v in delta]])  # -Δ - t <= 0
    block(3 * n, [(s0 + node, -ones_n), (v0 + node, ones_n)])  # v - s <= 0
    block(3 * n, [(s0 + node, -ones_n), (v0 + node, -ones_n)])  # -v - s <= 0
    block(3 * m, [(t0 + seg, ones_m)])  # t <= dmax
    block(3 * n, [(p0 + node, -ones_n)])  # -p <= -P_lo
    block(3 * n, [(p0 + node, ones_n)])  # p <= P_hi
    block(3 * n, [(v0 + node, -ones_n)])  # -v <= -V_lo
    block(3 * n, [(v0 + node, ones_n)])  # v <= V_hi
    matrix = sp.csc_matrix(
        (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
        shape=(count, ncol),
    )
    matrix.sort_indices()

    def flat(a: FloatArray) -> FloatArray:
        return np.asarray(a, dtype=float).ravel(order="F")

    b = np.concatenate(
        [
            np.zeros(3 * m + 6 * m + 6 * n),
            np.repeat(np.asarray(dmax, dtype=float), m),
            0.0 - flat(P_lo),  # not -P_lo: a zero bound is +0.0, as cvxpy writes it
            flat(P_hi),
            0.0 - flat(V_lo),
            flat(V_hi),
        ]
    )
    row_lo = np.concatenate([b[: 3 * m], np.full(count - 3 * m, -np.inf)])
    c = np.concatenate([np.ones(3 * m), np.full(3 * n, 1e-3 * T), np.zeros(6 * n)])
    return GuessLp(n, c, matrix.indptr, matrix.indices, matrix.data, row_lo, b)


def solve_guess_lp(lp: GuessLp) -> tuple[str, FloatArray | None]:
    """Solve ``lp`` with HiGHS: its status (``"optimal"`` or HiGHS's own words) and the
    ``(n, 3)`` positions, or ``None`` when there is no optimal solution."""
    import highspy

    with silenced_solver_stdout():
        h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    model = highspy.HighsModel()
    hlp = model.lp_
    nrow, ncol = lp.shape
    hlp.num_col_ = ncol
    hlp.num_row_ = nrow
    hlp.offset_ = 0
    hlp.col_cost_ = lp.c
    hlp.row_lower_ = np.where(np.isfinite(lp.row_lo), lp.row_lo, -highspy.kHighsInf)
    hlp.row_upper_ = lp.row_hi
    hlp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    hlp.a_matrix_.start_ = lp.start
    hlp.a_matrix_.index_ = lp.index
    hlp.a_matrix_.value_ = lp.value
    hlp.col_lower_ = np.full(ncol, -highspy.kHighsInf)
    hlp.col_upper_ = np.full(ncol, highspy.kHighsInf)
    h.passModel(model)
    with silenced_solver_stdout():
        h.run()
    status = h.modelStatusToString(h.getModelStatus())
    if status != "Optimal":
        return _STATUS.get(status, status.lower()), None
    x = np.asarray(h.getSolution().col_value, dtype=float)
    n = lp.n
    p0 = 3 * (n - 1) + 3 * n
    return "optimal", x[p0 : p0 + 3 * n].reshape((n, 3), order="F")
