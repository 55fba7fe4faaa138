"""A minimal SX modelling layer over CasADi."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]


class _SXModel:
    """A minimal modelling layer over CasADi SX: variables with bounds and constraints.

    casadi.Opti builds MX graphs, and expanding them to SX for IPOPT cost more than the
    solve itself (``docs/decisions/refine-nlp-build.md``), so the NLP is built in SX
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
        #: Per block of ``_g``: whether it may be nonlinear in the variables (linear
        #: blocks add nothing to the Hessian of the Lagrangian).
        self._nonlinear: list[bool] = []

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

    def constrain(
        self, expr: Any, lower: float = 0.0, upper: float = np.inf, nonlinear: bool = False
    ) -> None:
        """``lower <= expr <= upper``; ``nonlinear`` must be set for any block that is not
        affine in the variables (the Hessian is built from those blocks only)."""
        flat = self.ca.vec(expr)
        if flat.numel() == 0:
            return
        self._g.append(flat)
        self._lbg.append(np.full(flat.numel(), lower))
        self._ubg.append(np.full(flat.numel(), upper))
        self._nonlinear.append(nonlinear)

    def at_least(self, expr: Any, bound: Any, nonlinear: bool = False) -> None:
        """``expr >= bound`` elementwise (``bound`` may be the robustness variable)."""
        self.constrain(expr - bound, nonlinear=nonlinear)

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

    def nonlinear_rows(self, blocks: range | None = None) -> NDArray[np.int64]:
        """Indices of the rows of the blocks marked nonlinear, into :attr:`g` or, for a
        range of ``blocks``, into :meth:`rows` of those blocks."""
        blocks = range(len(self._g)) if blocks is None else blocks
        parts, start = [], 0
        for i in blocks:
            size = self._g[i].numel()
            if self._nonlinear[i]:
                parts.append(np.arange(start, start + size))
            start += size
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def rows(self, blocks: range) -> Any:
        """The rows of a range of blocks of ``_g``, stacked."""
        return self.ca.vertcat(self.ca.SX(0, 1), *self._g[blocks.start : blocks.stop])

    def row_bounds(self, blocks: range) -> tuple[FloatArray, FloatArray]:
        """``(lbg, ubg)`` of the rows of a range of blocks of ``_g``."""
        lower = self._lbg[blocks.start : blocks.stop]
        upper = self._ubg[blocks.start : blocks.stop]
        return np.concatenate([np.zeros(0), *lower]), np.concatenate([np.zeros(0), *upper])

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
