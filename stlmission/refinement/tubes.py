"""The tube rows of the refinement NLP: a scan's ``tube`` predicate on a window of the
path, re-centred between rounds through parameters (no rebuild)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.maths.stl.environment import Path
from stlmission.maths.stl.smooth import (
    WINDOW_SEGMENT_VALUES,
    path_window_first,
    path_window_offset_expr,
    path_window_values,
)

FloatArray = NDArray[np.float64]

#: Path segments a tube row's window spans (it is re-centred on every solution).
TUBE_WINDOW_SEGMENTS = 7


@dataclass(eq=False)
class _TubeRow:
    """One sample's ``tube`` predicate ``bound <= radius − ‖p − P(σ(p))‖``, encoded over
    the window of ``count`` path segments that starts at segment ``first``."""

    drone: str
    index: int
    path_name: str
    path: Path
    count: int
    radius: float
    bound: Any
    first: int


class _TubeRows:
    """The tube part of :class:`~stlmission.refinement.nlp._FixedNLP` (a mixin: the NLP
    provides ``ca``, ``S``, ``reference``, ``tubes``, ``_env``, the ``_tube_*``
    caches and ``_window_cache``)."""

    ca: Any
    S: dict[str, Any]
    reference: dict[str, FloatArray]
    tubes: list[_TubeRow]
    _env: Any
    _tube_g: Any
    _tube_p: Any
    _tube_groups: list[list[int]]
    _window_cache: dict[tuple[str, int, int], tuple[FloatArray, float, float]]

    def _tube(self, formula: Any, index: int, bound: Any) -> None:
        """``bound <= radius − ‖p − P(σ(p))‖`` at sample ``index``, exactly and smoothly
        in squared form: ``(radius − bound)² ≥ ‖p − P(σ)‖²`` with ``radius − bound ≥ 0``.

        P is written over a window of :data:`TUBE_WINDOW_SEGMENTS` path segments centred
        on the reference sample, with σ(p) constrained to the window's span interval,
        where the window's P *is* the path's (see
        :func:`~stlmission.maths.stl.smooth.path_window_offset_expr`): every row is exact, with a
        few ramps instead of one per path station. The window's segments are parameters
        of the NLP, so :meth:`recentre_tubes` moves it along the path without a rebuild.
        The rows are built in :meth:`_tube_symbols`, vectorised per drone and path.
        """
        path = self._env.path(formula.path)
        count = min(TUBE_WINDOW_SEGMENTS, len(path.spans) - 1)
        reference = self.reference[formula.drone][index] - np.asarray(path.origin)
        first = path_window_first(path, float(np.dot(reference, path.direction)), count)
        self.tubes.append(
            _TubeRow(formula.drone, index, formula.path, path, count, formula.radius, bound, first)
        )

    def _tube_symbols(self) -> None:
        """Build the tube rows once: per (drone, path), slack rows, squared-distance rows
        and σ rows, over a parameter matrix of one window per row."""
        if self._tube_g is not None:
            return
        ca = self.ca
        groups: dict[tuple[str, str], list[int]] = {}
        for k, tube in enumerate(self.tubes):
            groups.setdefault((tube.drone, tube.path_name), []).append(k)
        g: list[Any] = []
        p: list[Any] = []
        for (drone, _), members in groups.items():
            first = self.tubes[members[0]]
            rows = self.S[drone][[self.tubes[k].index for k in members], :]
            values = ca.SX.sym(
                f"tube{len(p)}", len(members), 3 + WINDOW_SEGMENT_VALUES * first.count
            )
            offset, sigma = path_window_offset_expr(rows, first.path, values, first.count)
            slack = ca.vertcat(*(self.tubes[k].radius - self.tubes[k].bound for k in members))
            g.append(ca.vertcat(slack, slack * slack - ca.sum2(offset * offset), sigma))
            p.append(ca.vec(values))
        self._tube_groups = list(groups.values())
        self._tube_g = ca.vertcat(*g) if g else ca.SX(0, 1)
        self._tube_p = ca.vertcat(*p) if p else ca.SX(0, 1)

    def _window(self, tube: _TubeRow) -> tuple[FloatArray, float, float]:
        """:func:`~stlmission.maths.stl.smooth.path_window_values` of the tube's window, cached:
        the samples of a scan share a few windows, and every round asks for all of them."""
        cache = self._window_cache
        key = (tube.path_name, tube.first, tube.count)
        if key not in cache:
            cache[key] = path_window_values(tube.path, tube.first, tube.count)
        return cache[key]

    def recentre_tubes(self, positions: Mapping[str, FloatArray]) -> int:
        """Centre every tube window on the sample of ``positions`` (sample grid).

        The solution stays exact in its new window (its σ lies in both), so robustness
        cannot drop. Returns how many windows had σ on a bound that the move opens, i.e.
        where the window may have held the solution back.
        """
        tight = 0
        for tube in self.tubes:
            p = positions[tube.drone][tube.index]
            sigma = float(np.dot(p - tube.path.origin, tube.path.direction))
            _, lo, hi = self._window(tube)
            first = path_window_first(tube.path, sigma, tube.count)
            if first != tube.first and min(abs(sigma - lo), abs(hi - sigma)) < 1e-4:
                tight += 1
            tube.first = first
        return tight

    def _tube_rows(self) -> tuple[Any, Any, FloatArray, FloatArray, FloatArray]:
        """The tube rows, their parameters, bounds and parameter values."""
        self._tube_symbols()
        lbg: list[float] = []
        ubg: list[float] = []
        values = []
        for members in self._tube_groups:
            windows = [self._window(self.tubes[k]) for k in members]
            values.append(np.array([v for v, _, _ in windows]).flatten("F"))
            lbg += [0.0] * (2 * len(members)) + [lo for _, lo, _ in windows]
            ubg += [np.inf] * (2 * len(members)) + [hi for _, _, hi in windows]
        flat = np.concatenate(values) if values else np.zeros(0)
        return self._tube_g, self._tube_p, np.array(lbg), np.array(ubg), flat
