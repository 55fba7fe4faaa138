r"""Batched real polynomials on the unit interval, for robustness between samples.

A polynomial is an array of ascending coefficients on the last axis,
:math:`c(u) = \sum_j c_j u^j`, :math:`u \in [0, 1]` (one sample cell). Batches are any
leading shape. :func:`unit_roots` finds every real root in [0, 1] of a batch at once:
the eigenvalues of the companion matrices (``numpy.linalg.eigvals`` on a stack),
grouped by effective degree, polished by two Newton steps. The extremum of a
polynomial on [0, 1] is at an end or at a root of its derivative, which makes
:func:`unit_range` exact (to round-off).
"""

from __future__ import annotations

import numpy as np

from stlmission.kernel._types import FloatArray

#: A coefficient below this fraction of a polynomial's largest one counts as zero when
#: its degree is found (its roots would lie beyond 1e12, far outside [0, 1]).
_DEGREE_RTOL = 1e-13
#: Eigenvalues with an imaginary part up to this are kept as real candidates: a double
#: root comes out as a pair ±1e-8 i. A spurious candidate costs one evaluation, never
#: soundness (an extremum is evaluated on the true function).
_IMAG_TOL = 1e-5


def poly_eval(c: FloatArray, u: FloatArray) -> FloatArray:
    """``c(u)`` for coefficients ``c`` (..., D+1) at points ``u`` (..., K): shape (..., K)."""
    out = np.zeros(np.broadcast_shapes((*c.shape[:-1], 1), u.shape))
    for j in range(c.shape[-1] - 1, -1, -1):
        out = out * u + c[..., j : j + 1]
    return out


def poly_der(c: FloatArray) -> FloatArray:
    """The derivative d/du: coefficients (..., D)."""
    degree = c.shape[-1] - 1
    if degree == 0:
        return np.zeros_like(c)
    result: FloatArray = c[..., 1:] * np.arange(1, degree + 1, dtype=float)
    return result


def poly_mul(a: FloatArray, b: FloatArray) -> FloatArray:
    """The product, coefficients (..., Da + Db + 1)."""
    shape = np.broadcast_shapes(a.shape[:-1], b.shape[:-1])
    out = np.zeros((*shape, a.shape[-1] + b.shape[-1] - 1))
    for j in range(a.shape[-1]):
        out[..., j : j + b.shape[-1]] += a[..., j : j + 1] * b
    return out


def poly_norm2(c: FloatArray) -> FloatArray:
    """``Σ_axis c_axis(u)²`` of a vector polynomial (..., 3, D+1): (..., 2D+1)."""
    result = poly_mul(c[..., 0, :], c[..., 0, :])
    for j in range(1, c.shape[-2]):
        result = result + poly_mul(c[..., j, :], c[..., j, :])
    return result


def unit_roots(c: FloatArray) -> FloatArray:
    """The real roots in [0, 1] of each polynomial of ``c`` (..., D+1), NaN-padded to
    shape (..., D). May hold spurious near-real roots (see :data:`_IMAG_TOL`); an
    identically zero polynomial has none."""
    lead = c.shape[:-1]
    degree = c.shape[-1] - 1
    flat = c.reshape(-1, degree + 1)
    out = np.full((flat.shape[0], max(degree, 1)), np.nan)
    if degree < 1:
        return out.reshape((*lead, 1))
    scale = np.abs(flat).max(axis=1)
    significant = np.abs(flat) > _DEGREE_RTOL * scale[:, None]
    eff = np.where(significant.any(axis=1), degree - np.argmax(significant[:, ::-1], axis=1), 0)
    for d in range(1, degree + 1):
        rows = np.flatnonzero(eff == d)
        if rows.size == 0:
            continue
        monic = flat[rows, :d] / flat[rows, d : d + 1]
        companion = np.zeros((rows.size, d, d))
        companion[:, 0, :] = -monic[:, ::-1]
        if d > 1:
            companion[:, np.arange(1, d), np.arange(d - 1)] = 1.0
        eig = np.linalg.eigvals(companion)
        real = np.where(np.abs(eig.imag) <= _IMAG_TOL, eig.real, np.nan)
        real = _polish(flat[rows, : d + 1], real)
        inside = (real >= -1e-9) & (real <= 1.0 + 1e-9)
        out[rows, :d] = np.where(inside, np.clip(real, 0.0, 1.0), np.nan)
    return out.reshape((*lead, out.shape[-1]))


def _polish(c: FloatArray, roots: FloatArray) -> FloatArray:
    """Two Newton steps on each root (NaN stays NaN; a step that does not lower |c| is
    not taken)."""
    dc = poly_der(c)
    for _ in range(2):
        value = poly_eval(c, roots)
        slope = poly_eval(dc, roots)
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(slope != 0.0, value / slope, 0.0)
        moved = roots - step
        better = np.abs(poly_eval(c, moved)) < np.abs(value)
        roots = np.where(better, moved, roots)
    return roots


def unit_range(c: FloatArray) -> tuple[FloatArray, FloatArray]:
    """The exact minimum and maximum of each polynomial of ``c`` (..., D+1) on [0, 1]."""
    candidates = np.concatenate(
        [np.zeros((*c.shape[:-1], 1)), np.ones((*c.shape[:-1], 1)), unit_roots(poly_der(c))],
        axis=-1,
    )
    values = poly_eval(c, np.nan_to_num(candidates, nan=0.0))
    return values.min(axis=-1), values.max(axis=-1)


def positions_at(polys: FloatArray, u: FloatArray) -> FloatArray:
    """Positions (k, K, 3) of cell polynomials (k, 3, D+1) at (k, K) (NaN → u = 0)."""
    uu = np.nan_to_num(u, nan=0.0)[:, None, :]
    result: FloatArray = np.moveaxis(poly_eval(polys, uu), 1, 2)
    return result


def norm_range(vec: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Exact min and max over each cell of ‖vec(u)‖ for vector polynomials (k, 3, D+1)."""
    k = vec.shape[0]
    u = np.concatenate(
        [np.zeros((k, 1)), np.ones((k, 1)), unit_roots(poly_der(poly_norm2(vec)))], axis=1
    )
    values = np.linalg.norm(positions_at(vec, u), axis=2)
    values = np.where(np.isnan(u), np.nan, values)
    return np.nanmin(values, axis=1), np.nanmax(values, axis=1)
