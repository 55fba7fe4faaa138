"""Row groups of the refinement NLP: each build of the solver differentiates only the
rows added since the previous one (issue #16).

The constraint vector ``g`` is an append-only list of :class:`RowGroup`; a group's
value, Jacobian and (for its nonlinear rows) Hessian of ``λ_b·g_b`` are CasADi SX
Functions built once, when the group is created. The solver's ``nlp_g``, ``jac_g`` and
``hess_lag`` (:func:`solver_functions`) are thin MX Functions that call the groups'
Functions and stack (values, Jacobian) or add (Hessian) their outputs, so a round that
adds a few hundred separation rows to an NLP of ~54k rows differentiates those rows
only, and the warm-start multipliers of the rebuilt solver are the old ones followed
by zeros.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray


@dataclass(frozen=True, eq=False)
class RowGroup:
    """Rows appended to ``g`` by one build: their Functions and what they hold.

    ``model`` indexes the blocks of the model's rows, ``obstacles`` the obstacle blocks
    of :class:`~stlmission.refinement.nlp._FixedNLP`, and ``tubes`` says whether the tube
    rows are in the group (rows in that order); the parameters are the tube windows' (if
    any), then the obstacle faces'. ``g`` maps ``(x, p_b)`` to the rows, ``jac`` to the
    rows and their Jacobian, ``hess`` maps ``(x, p_b, λ_b)`` to the upper triangle of
    the Hessian of ``λ_b·g_b`` (``None``: no nonlinear row, or no exact Hessian).
    """

    model: range
    tubes: bool
    obstacles: range
    rows: int
    params: int
    g: Any
    jac: Any
    hess: Any | None


def group_functions(
    x: Any, p: Any, g: Any, nonlinear: NDArray[np.int64], exact_hessian: bool, name: str
) -> tuple[Any, Any, Any | None]:
    """The SX Functions ``(g, jac, hess)`` of one group of rows ``g(x, p)`` (see
    :class:`RowGroup`); the Hessian is taken over the ``nonlinear`` rows only (indices
    into ``g``; every other row must be affine in ``x``)."""
    import casadi as ca

    values = ca.Function(f"{name}_g", [x, p], [g], ["x", "p"], ["g"])
    jacobian = ca.Function(
        f"{name}_jac_g", [x, p], [g, ca.jacobian(g, x)], ["x", "p"], ["g", "jac_g_x"]
    )
    if not exact_hessian or nonlinear.size == 0:
        return values, jacobian, None
    lam = ca.SX.sym(f"{name}_lam", g.numel())
    rows = nonlinear.tolist()
    hessian = ca.triu(ca.hessian(ca.dot(lam[rows], g[rows]), x)[0])
    return values, jacobian, ca.Function(f"{name}_hess", [x, p, lam], [hessian])


def objective_functions(
    x: Any, f: Any, exact_hessian: bool, objective_hessian: Any = None
) -> tuple[Any, Any]:
    """The objective's ``(f, ∇f)`` Function of ``x`` and the upper triangle of its
    Hessian: a constant CasADi matrix (``objective_hessian``, a scipy sparse matrix), a
    Function of ``x`` (CasADi differentiates ``f`` twice) or ``None`` (no exact Hessian).
    The objective must not depend on the parameters."""
    import casadi as ca

    gradient = ca.Function("objective", [x], [f, ca.gradient(f, x)])
    if not exact_hessian:
        return gradient, None
    if objective_hessian is not None:
        return gradient, ca.triu(ca.DM(objective_hessian))
    return gradient, ca.Function("objective_hess", [x], [ca.triu(ca.hessian(f, x)[0])])


def solver_functions(
    nx: int, objective: tuple[Any, Any], groups: list[RowGroup]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The MX problem ``{"x", "p", "f", "g"}`` for ``nlpsol`` and its ``grad_f``,
    ``jac_g`` and ``hess_lag`` options, over ``groups`` in order.

    ``p`` and IPOPT's ``λ_g`` are split into the groups' parts; the Jacobian stacks the
    groups' Jacobians, the Hessian of the Lagrangian adds ``λ_f`` times the objective's
    to the groups' (all upper triangles, so their sum is one). Building these costs
    milliseconds: the differentiation is in the groups' SX Functions.
    """
    import casadi as ca

    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", sum(group.params for group in groups))
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", sum(group.rows for group in groups))
    ps = ca.vertsplit(p, np.cumsum([0] + [group.params for group in groups]).tolist())
    lams = ca.vertsplit(lam_g, np.cumsum([0] + [group.rows for group in groups]).tolist())
    f, grad_f = objective[0](x)
    g = ca.vertcat(*(group.g(x, p_b) for group, p_b in zip(groups, ps, strict=True)))
    jacobians = [group.jac(x, p_b)[1] for group, p_b in zip(groups, ps, strict=True)]
    derivatives = {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [x, p], [g, ca.vertcat(*jacobians)], ["x", "p"],
                             ["g", "jac_g_x"]),
    }  # fmt: skip
    hessian_f = objective[1]
    if hessian_f is not None:
        hessian = lam_f * (hessian_f(x) if isinstance(hessian_f, ca.Function) else hessian_f)
        for group, p_b, lam_b in zip(groups, ps, lams, strict=True):
            if group.hess is not None:
                hessian += group.hess(x, p_b, lam_b)
        derivatives["hess_lag"] = ca.Function(
            "nlp_hess_l", [x, p, lam_f, lam_g], [hessian], ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )  # fmt: skip
    return {"x": x, "p": p, "f": f, "g": g}, derivatives
