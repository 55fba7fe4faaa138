"""IPOPT pieces of the refinement NLP: warm-start options, derivative functions of a
single row group, the iteration callback (progress and the time limit) and the record of
the solvers built (:func:`observe_solver_builds`)."""

from __future__ import annotations

import contextlib
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.kernel.progress import status
from stlmission.refinement.groups import (
    RowGroup,
    group_functions,
    objective_function,
    solver_functions,
)
from stlmission.refinement.problem import Progress

FloatArray = NDArray[np.float64]

#: IPOPT starts from the given point and multipliers, with a small barrier parameter:
#: the first round starts from the allocation's guess (multipliers zero), every later
#: round from the previous round's primal-dual solution, which is optimal but for the
#: few faces, windows and terms that changed. A tenth of IPOPT's default barrier would
#: push that solution back into the interior; 1e-3 keeps it (19 instead of 47 iterations
#: on nrel5mw_3uav, 28 instead of 37 on mockup_2uav, same robustness).
WARM_START_OPTIONS = {
    "ipopt.warm_start_init_point": "yes",
    "ipopt.warm_start_bound_push": 1e-6,
    "ipopt.warm_start_mult_bound_push": 1e-6,
    "ipopt.mu_init": 1e-3,
}


@dataclass(frozen=True)
class SolverBuild:
    """The size of one IPOPT solver the refinement built: variables, constraint rows,
    nonzeros of the constraint Jacobian and of the Lagrangian Hessian's upper triangle
    (the affine rows left out; ``None`` with a quasi-Newton Hessian)."""

    variables: int
    rows: int
    jac_nnz: int
    hess_nnz: int | None


_observers: list[Callable[[SolverBuild], None]] = []


@contextlib.contextmanager
def observe_solver_builds() -> Iterator[list[SolverBuild]]:
    """Record every IPOPT solver the refinement builds inside the block.

    Yields the list the :class:`SolverBuild` of each build is appended to, in order
    (what a benchmark reads the NLP's size from). Nothing is recorded, and the sizes are
    not computed, outside such a block.
    """
    builds: list[SolverBuild] = []
    _observers.append(builds.append)
    try:
        yield builds
    finally:
        _observers.remove(builds.append)


def report_build(nlp: Mapping[str, Any], derivatives: Mapping[str, Any]) -> None:
    """Tell the observers (:func:`observe_solver_builds`) of a solver built from the
    problem ``nlp`` and its derivative functions (``jac_g``, ``hess_lag``)."""
    if not _observers:
        return
    hessian = derivatives.get("hess_lag")
    build = SolverBuild(
        variables=int(nlp["x"].numel()),
        rows=int(nlp["g"].numel()),
        jac_nnz=int(derivatives["jac_g"].sparsity_out(1).nnz()),
        hess_nnz=None if hessian is None else int(hessian.sparsity_out(0).nnz()),
    )
    for observer in _observers:
        observer(build)


def derivative_functions(
    x: Any,
    p: Any,
    f: Any,
    g: Any,
    nonlinear: NDArray[np.int64],
    exact_hessian: bool,
    objective_hessian: Any = None,
) -> dict[str, Any]:
    """IPOPT's derivative functions of the NLP ``min f(x) s.t. g(x, p)`` as one row group,
    for ``nlpsol``'s ``grad_f``, ``jac_g`` and ``hess_lag`` options, with the Hessian of
    the Lagrangian taken over the objective and the ``nonlinear`` rows of ``g`` only.

    ``objective_hessian`` is the objective's Hessian if it is constant (a scipy sparse
    matrix, e.g. :func:`~stlmission.refinement.primitive.effort_hessian`); ``None``:
    CasADi differentiates ``f`` twice. ``f`` must not depend on ``p``.

    Every other row is affine in ``x`` and adds nothing to that Hessian, which CasADi's
    own ``nlp_hess_l`` would differentiate twice anyway (the build-time measurements are
    in ``docs/decisions/refine-nlp-build.md``). The refinement NLP itself keeps its rows
    in several groups (:mod:`.groups`), so that a rebuild differentiates only the rows
    added since the previous build.
    """
    objective = (f, objective_hessian)
    functions = group_functions(x, p, g, nonlinear, exact_hessian, "rows", objective)
    group = RowGroup(range(0), False, range(0), g.numel(), p.numel(), *functions)
    return solver_functions(x.numel(), objective_function(x, f), [group])[1]


def _progress_callback(
    nx: int, ng: int, r_index: int, report: Progress | None, deadline: float | None
) -> Any:
    """An IPOPT iteration callback that shows the robustness variable at every iteration
    (:func:`stlmission.kernel.progress.status`), logs it every 25 iterations
    and stops the solver at ``deadline`` (a ``perf_counter`` time; a re-used solver keeps
    the ``max_wall_time`` of its first solve).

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
            if report is not None:
                r = float(arg[0][r_index])
                text = f"IPOPT iteration {self.iteration}, smooth robustness {r:.4g} m"
                status(report, "refine", text)
                if self.iteration % 25 == 0:
                    report(f"  refine: {text}")
            self.iteration += 1
            return [int(deadline is not None and time.perf_counter() >= deadline)]

    return IpoptProgress()
