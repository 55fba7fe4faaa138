r"""The export certificate between samples, for the formats whose consumer's interpolation
is a known piecewise polynomial: ``poly`` (the Crazyflie evaluates the file's pieces) and
``px4``/``csv`` under the certificate's consumer model (the quintic Hermite interpolant
of each pair of rows, :func:`~stlmission.export.offboard.hermite_positions`).

The consumer's position is a polynomial on each piece :math:`[s_k, s_k + d_k]`,
:math:`p(t) = \sum_j c_{kj} (t - s_k)^j`. On a certificate grid of cells
:math:`[t_0 + i\,\delta, t_0 + (i + 1)\delta]` that never straddle a piece boundary
(:func:`aligned_period`: the plan's sample period divided by the smallest integer that
puts every boundary on the grid), each cell's polynomial in :math:`u \in [0, 1]` is
:math:`\sum_j c_{kj} (\tau_0 + \delta u)^j` expanded binomially, which is what
:class:`~stlmission.maths.stl.continuous.PiecewiseTrace` takes: the continuous
robustness bound of :mod:`stlmission.maths.stl.continuous` then holds for the
consumer's trajectory at every instant, not only at the samples. Before the first
piece and after the last the consumer holds its position (a constant).
"""

from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.maths.stl import Trace
from stlmission.maths.stl.continuous import PiecewiseTrace

#: Largest subdivision of the plan's sample period tried for the certificate grid.
MAX_SUBDIVISION = 50
_TOL = 1e-6


@dataclass(frozen=True, eq=False)
class Pieces:
    """A consumer's position as polynomial pieces in the mission frame: piece k starts at
    ``starts[k]`` (plan clock, s), lasts ``durations[k]`` and has ``coefficients[k]``
    (3, D + 1), ascending powers of the time since its start (s)."""

    starts: FloatArray
    durations: FloatArray
    coefficients: FloatArray

    def __post_init__(self) -> None:
        if self.coefficients.ndim != 3 or self.coefficients.shape[:2] != (len(self.starts), 3):
            raise ValueError("Expected coefficients of shape (pieces, 3, D + 1).")

    @property
    def boundaries(self) -> FloatArray:
        return np.concatenate([self.starts, [self.starts[-1] + self.durations[-1]]])

    def at(self, times: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Position and velocity at ``times`` (held outside the pieces)."""
        t = np.clip(np.asarray(times, dtype=float), self.starts[0], self.boundaries[-1])
        k = np.clip(np.searchsorted(self.starts, t, side="right") - 1, 0, len(self.starts) - 1)
        tau = (t - self.starts[k])[:, None]
        c = self.coefficients[k]
        powers = np.arange(c.shape[2])
        p = np.sum(c * tau[:, :, None] ** powers, axis=2)
        v = np.sum(c[:, :, 1:] * powers[1:] * tau[:, :, None] ** (powers[1:] - 1), axis=2)
        return p, v

    def cells(self, t0: float, period_s: float, n_cells: int) -> FloatArray:
        """The (n_cells, 3, D + 1) polynomials in u of the grid's cells (see the module
        docs); cells must not straddle a boundary (:func:`aligned_period`)."""
        degree = self.coefficients.shape[2] - 1
        starts = t0 + period_s * np.arange(n_cells)
        mid = starts + 0.5 * period_s
        k = np.clip(np.searchsorted(self.starts, mid, side="right") - 1, 0, len(self.starts) - 1)
        end = self.boundaries[-1]
        c = self.coefficients[k].copy()
        outside = (mid < self.starts[0]) | (mid > end)
        tau0 = np.clip(starts, self.starts[0], end) - self.starts[k]
        # shift[i, j, m]: the u^m coefficient of (tau0_i + period u)^j.
        shift = np.zeros((n_cells, degree + 1, degree + 1))
        for j in range(degree + 1):
            for m in range(j + 1):
                shift[:, j, m] = comb(j, m) * tau0 ** (j - m) * period_s**m
        out = np.einsum("iaj,ijm->iam", c, shift)
        if np.any(outside):  # held: the constant position at the nearest end
            ends = np.where(mid < self.starts[0], self.starts[0], end)[outside]
            held, _ = self.at(np.asarray(ends, dtype=float))
            out[outside] = 0.0
            out[outside, :, 0] = held
        return np.asarray(out, dtype=float)


def aligned_period(pieces: list[Pieces], t0: float, period_s: float) -> float | None:
    """The plan's period divided by the smallest integer (at most
    :data:`MAX_SUBDIVISION`) that puts every piece boundary on the grid from ``t0``;
    None if there is none."""
    bounds = np.concatenate([p.boundaries for p in pieces]) - t0
    for k in range(1, MAX_SUBDIVISION + 1):
        steps = bounds * k / period_s
        if np.all(np.abs(steps - np.round(steps)) <= _TOL * max(1.0, k)):
            return period_s / k
    return None


def piecewise_trace(
    pieces: dict[str, Pieces], t0: float, period_s: float, n_samples: int
) -> PiecewiseTrace:
    """The consumers' :class:`PiecewiseTrace` on the grid of ``n_samples`` from ``t0``."""
    times = np.asarray(t0 + period_s * np.arange(n_samples), dtype=float)
    positions, velocities, polys = {}, {}, {}
    for name, p in pieces.items():
        positions[name], velocities[name] = p.at(times)
        polys[name] = p.cells(t0, period_s, n_samples - 1)
    samples = Trace(dt=period_s, positions=positions, velocities=velocities, t0=t0)
    return PiecewiseTrace(samples, polys)
