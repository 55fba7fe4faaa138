"""Row groups of the refinement NLP: each build of the solver differentiates only the
rows added since the previous one (issue #16).

The constraint vector ``g`` is an append-only list of :class:`RowGroup`; a group's
value, Jacobian and (for its nonlinear rows) Hessian of ``λ_b·g_b`` are CasADi SX
Functions built once, when the group is created. The solver's ``nlp_g``, ``jac_g`` and
``hess_lag`` (:func:`solver_functions`) are thin MX Functions that call the groups'
Functions and stack (values, Jacobian) or add (Hessian) their outputs, so a round that
adds a few hundred separation rows to an NLP of ~54k rows differentiates those rows
only, and the warm-start multipliers of the rebuilt solver are the old ones followed
by zeros. The first build and the iterates are those of a single group; the
measurements are in ``docs/decisions/refine-nlp-build.md``.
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
    rows and their Jacobian; ``hess`` maps ``(x, p_b, λ_f, λ_b)`` to the upper triangle
    of the Hessian of ``λ_b·g_b`` (plus ``λ_f`` times the objective's in the first
    group; ``None``: no nonlinear row and no objective, or no exact Hessian). ``jac``
    and ``hess`` have the signatures of ``nlpsol``'s ``jac_g`` and ``hess_lag``, so that
    a solver of one group uses them directly.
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
    x: Any,
    p: Any,
    g: Any,
    nonlinear: NDArray[np.int64],
    exact_hessian: bool,
    name: str,
    objective: tuple[Any, Any] | None = None,
) -> tuple[Any, Any, Any | None]:
    """The SX Functions ``(g, jac, hess)`` of one group of rows ``g(x, p)``
    (see :class:`RowGroup`); the Hessian is taken over the ``nonlinear`` rows only
    (indices into ``g``; every other row must be affine in ``x``).

    ``objective`` is ``(f, H_f)``, the objective (a function of ``x`` only) and its
    Hessian if constant (a scipy sparse matrix, e.g.
    :func:`~stlmission.refinement.primitive.effort_hessian`; ``None``: CasADi
    differentiates ``f`` twice), to fold into this group's Hessian (the first group's:
    the objective does not change between builds).
    """
    import casadi as ca

    values = ca.Function(f"{name}_g", [x, p], [g], ["x", "p"], ["g"])
    jac = ca.Function(f"{name}_jac_g", [x, p], [g, ca.jacobian(g, x)], ["x", "p"], ["g", "jac_g_x"])
    if not exact_hessian or (nonlinear.size == 0 and objective is None):
        return values, jac, None
    lam_f = ca.SX.sym(f"{name}_lam_f")
    lam = ca.SX.sym(f"{name}_lam", g.numel())
    rows = nonlinear.tolist()
    lagrangian = ca.dot(lam[rows], g[rows]) if rows else ca.SX(0)
    constant = ca.SX(x.numel(), x.numel())
    if objective is not None:
        if objective[1] is None:
            lagrangian += lam_f * objective[0]
        else:
            constant = lam_f * ca.DM(objective[1])
    hessian = ca.triu(constant + ca.hessian(lagrangian, x)[0])
    hess = ca.Function(
        f"{name}_hess_l", [x, p, lam_f, lam], [hessian], ["x", "p", "lam_f", "lam_g"],
        ["triu_hess_gamma_x_x"],
    )  # fmt: skip
    return values, jac, hess


def objective_function(x: Any, f: Any) -> Any:
    """The SX Function ``x -> (f, ∇f)`` of the objective (a function of ``x`` only)."""
    import casadi as ca

    return ca.Function("objective", [x], [f, ca.gradient(f, x)])


def solver_functions(
    nx: int, objective: Any, groups: list[RowGroup]
) -> tuple[dict[str, Any], dict[str, Any]]:
    """The MX problem ``{"x", "p", "f", "g"}`` for ``nlpsol`` and its ``grad_f``,
    ``jac_g`` and ``hess_lag`` options, over ``groups`` in order; ``objective`` is the
    Function ``x -> (f, ∇f)``.

    A single group's SX Functions are the solver's. Otherwise ``p`` and IPOPT's ``λ_g``
    are split into the groups' parts, the Jacobian's nonzeros are the groups' gathered
    into the stacked sparsity, and the Hessian of the Lagrangian adds the groups' (upper
    triangles, so their sum is one; the small later groups first). Building these costs
    milliseconds: the differentiation is in the groups' SX Functions.
    """
    import casadi as ca

    x = ca.MX.sym("x", nx)
    p = ca.MX.sym("p", sum(group.params for group in groups))
    lam_f = ca.MX.sym("lam_f")
    lam_g = ca.MX.sym("lam_g", sum(group.rows for group in groups))
    ps = ca.vertsplit(p, np.cumsum([0] + [group.params for group in groups]).tolist())
    lams = ca.vertsplit(lam_g, np.cumsum([0] + [group.rows for group in groups]).tolist())
    f, grad_f = objective(x)
    g = ca.vertcat(*(group.g(x, p_b) for group, p_b in zip(groups, ps, strict=True)))
    problem = {"x": x, "p": p, "f": f, "g": g}
    derivatives = {
        "grad_f": ca.Function("nlp_grad_f", [x, p], [f, grad_f], ["x", "p"], ["f", "grad_f_x"])
    }
    if len(groups) == 1:  # the group's own SX Functions: no MX call at all
        derivatives["jac_g"] = groups[0].jac
        if groups[0].hess is not None:
            derivatives["hess_lag"] = groups[0].hess
        return problem, derivatives
    outputs = [group.jac(x, p_b) for group, p_b in zip(groups, ps, strict=True)]
    jacobian = _stacked(ca, [jacobian for _, jacobian in outputs])
    derivatives["jac_g"] = ca.Function(
        "nlp_jac_g", [x, p], [ca.vertcat(*(v for v, _ in outputs)), jacobian], ["x", "p"],
        ["g", "jac_g_x"],
    )  # fmt: skip
    hessians = [
        group.hess(x, p_b, lam_f, lam_b)
        for group, p_b, lam_b in zip(groups, ps, lams, strict=True)
        if group.hess is not None
    ]
    if hessians:
        hessian = hessians[0]
        if len(hessians) > 1:
            hessian = hessian + sum(hessians[2:], hessians[1])
        derivatives["hess_lag"] = ca.Function(
            "nlp_hess_l", [x, p, lam_f, lam_g], [hessian], ["x", "p", "lam_f", "lam_g"],
            ["triu_hess_gamma_x_x"],
        )  # fmt: skip
    return problem, derivatives


def _stacked(ca: Any, matrices: list[Any]) -> Any:
    """The vertical stack of sparse MX ``matrices``, by one gather of their nonzeros
    (``vertcat`` would transpose every part and the result)."""
    sparsities = [m.sparsity() for m in matrices]
    # Which entry of the concatenated nonzeros each nonzero of the stack is.
    offsets = np.cumsum([0] + [s.nnz() for s in sparsities])
    bounds = zip(sparsities, offsets, offsets[1:])
    numbered = ca.vertcat(*(ca.DM(s, np.arange(a, b) + 1.0) for s, a, b in bounds))
    order = np.asarray(numbered.nonzeros(), dtype=np.int64) - 1
    nonzeros = ca.vertcat(*(ca.sparsity_cast(m, ca.Sparsity.dense(m.nnz(), 1)) for m in matrices))
    return ca.MX(numbered.sparsity(), nonzeros[order.tolist()])
