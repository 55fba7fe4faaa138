"""The motion primitive's rows in the NLP, from :func:`stlmission.maths.dynamics.delta_rows`
(the one definition of Δ): waypoint dynamics, the exact acceleration bounds, and the
acceleration-effort regulariser with its constant Hessian."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.dynamics import ACCEL_DELTA_FACTOR, VELOCITY_GAIN, delta_rows
from stlmission.refinement.model import _SXModel


@dataclass(frozen=True)
class Effort:
    """One drone's effort ``Σ_j w_j ‖Δ_j‖²`` (an SX scalar), with what its Hessian needs:
    the variables ``P``, ``V``, the segment time and the per-axis weights
    ``w_j = 1 / (Δmax_j² N)``."""

    expr: Any
    P: Any
    V: Any
    segment_time_s: float
    weights: tuple[float, float, float]


def primitive_rows(
    model: _SXModel, P: Any, V: Any, segment_time_s: float, max_acceleration: FloatArray
) -> Effort:
    """Add ``V[1:] = V[:-1] + VELOCITY_GAIN / T · Δ`` and ``|Δ_j| <= Δmax_j`` for waypoint
    variables ``P``, ``V`` (``(N + 1) x 3`` each) and return the drone's effort."""
    import casadi as ca

    T = segment_time_s
    N = P.shape[0] - 1
    dp, dv = delta_rows(N, T)
    delta = ca.DM(dp) @ P + ca.DM(dv) @ V
    model.equal(V[1:, :], V[:-1, :] + (VELOCITY_GAIN / T) * delta)
    terms, weights = [], []
    for j in range(3):
        dmax = ACCEL_DELTA_FACTOR * max_acceleration[j] * T**2
        model.bounded(-dmax, delta[:, j], dmax)
        terms.append(ca.sumsqr(delta[:, j] / dmax) / N)
        weights.append(1.0 / (dmax**2 * N))
    return Effort(ca.sum1(ca.vertcat(*terms)), P, V, T, (weights[0], weights[1], weights[2]))


def effort_hessian(model: _SXModel, efforts: Sequence[Effort], scale: float) -> Any:
    """The constant Hessian of ``scale · Σ efforts`` in the model's variables, as a scipy
    CSC matrix: ``2 · scale · Σ_j w_j Mⱼᵀ Mⱼ`` with ``Mⱼ = [Dp Dv]`` on axis j's columns.

    Built from ``delta_rows``: CasADi's symbolic Hessian of the same sum grows with every
    waypoint.
    """
    import scipy.sparse as sp

    n = int(model.x.numel())
    blocks = []
    for effort in efforts:
        N = effort.P.shape[0] - 1
        dp, dv = (m.tocoo() for m in delta_rows(N, effort.segment_time_s))
        p0, v0 = model.offsets(effort.P).start, model.offsets(effort.V).start
        rows = np.concatenate([dp.row, dv.row])
        for j, w in enumerate(effort.weights):
            # CasADi vectorises column-major: axis j of P is P's entries j(N+1) .. (j+1)(N+1).
            cols = np.concatenate([p0 + j * (N + 1) + dp.col, v0 + j * (N + 1) + dv.col])
            values = np.concatenate([dp.data, dv.data]) * np.sqrt(2.0 * scale * w)
            blocks.append(sp.csr_matrix((values, (rows, cols)), shape=(N, n)))
    if not blocks:
        return sp.csc_matrix((n, n))
    stacked = sp.vstack(blocks).tocsc()
    return (stacked.T @ stacked).tocsc()
