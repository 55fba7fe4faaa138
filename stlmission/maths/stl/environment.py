"""Named regions (boxes, tapered segments, paths) that predicates refer to by name.

A formula may name a region (``in_box(d1, target_4)``) instead of spelling it out, so the
same text can be re-checked against the geometry it was planned for. The names are
resolved at evaluation time through an :class:`Environment`.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from stlmission.kernel._types import Vec3
from stlmission.kernel.artefacts.codec import meta
from stlmission.kernel.errors import SpecError


def _vec3(values: Iterable[float], what: str) -> Vec3:
    try:
        items = tuple(float(v) for v in values)
    except (TypeError, ValueError):
        raise SpecError(f"{what} must be 3 numbers") from None
    if len(items) != 3:
        raise SpecError(f"{what} must have 3 coordinates, got {len(items)}")
    if not all(math.isfinite(v) for v in items):
        raise SpecError(f"{what} must be finite, got {items}")
    return (items[0], items[1], items[2])


def _finite(value: float, what: str) -> float:
    try:
        number = float(value)
    except (TypeError, ValueError):
        raise SpecError(f"{what} must be a number, got {value!r}") from None
    if not math.isfinite(number):
        raise SpecError(f"{what} must be finite, got {number}")
    return number


@dataclass(frozen=True)
class Box:
    """Axis-aligned box ``lo <= p <= hi`` (metres).

    Parameters
    ----------
    lo, hi : sequence of 3 floats
        Lower and upper corners; ``lo[j] <= hi[j]`` on every axis.
    """

    lo: Vec3 = field(metadata=meta(key="min_m"))
    hi: Vec3 = field(metadata=meta(key="max_m"))

    def __post_init__(self) -> None:
        lo = _vec3(self.lo, "box lower corner")
        hi = _vec3(self.hi, "box upper corner")
        if any(a > b for a, b in zip(lo, hi, strict=True)):
            raise SpecError(f"box lower corner {lo} exceeds upper corner {hi}")
        object.__setattr__(self, "lo", lo)
        object.__setattr__(self, "hi", hi)


@dataclass(frozen=True)
class Segment:
    """Tapered segment: the axis ``a -> b`` with radius ``ra`` at ``a`` and ``rb`` at ``b``.

    The distance from a point p to its surface is ``||p - q(s)|| - r(s)`` where
    ``s = clamp(((p - a)·(b - a)) / ||b - a||², 0, 1)``, ``q(s) = a + s (b - a)`` and
    ``r(s) = ra + s (rb - ra)``. This is the cheap, smooth-enough surrogate of the distance
    to a blade or tower surface that the optimiser uses (it is exact for a cylinder away
    from the end caps).
    """

    a: Vec3 = field(metadata=meta(key="start_m"))
    b: Vec3 = field(metadata=meta(key="end_m"))
    ra: float = field(metadata=meta(key="radius_start_m"))
    rb: float = field(metadata=meta(key="radius_end_m"))

    def __post_init__(self) -> None:
        object.__setattr__(self, "a", _vec3(self.a, "segment start"))
        object.__setattr__(self, "b", _vec3(self.b, "segment end"))
        ra = _finite(self.ra, "segment start radius")
        rb = _finite(self.rb, "segment end radius")
        if ra < 0 or rb < 0:
            raise SpecError(f"segment radii must be >= 0, got {ra} and {rb}")
        object.__setattr__(self, "ra", ra)
        object.__setattr__(self, "rb", rb)


@dataclass(frozen=True)
class Path:
    r"""A curve parametrised by a span coordinate: the reference of a ``tube`` predicate.

    The span coordinate of a point p is :math:`\sigma(p) = (p - o)\cdot u` (``origin`` o,
    unit ``direction`` u). The curve passes through ``points`` :math:`P_j` at span
    coordinates ``spans`` :math:`\sigma_0 < \sigma_1 < \dots` (each point's own span
    coordinate is σ_j, checked to 1e-6 m) and is linear in σ in between:

    .. math::

        P(\sigma) = P_0 + \sum_j (P_{j+1} - P_j)\,
            \mathrm{clip}\Big(\frac{\sigma - \sigma_j}{\sigma_{j+1} - \sigma_j}, 0, 1\Big),

    held at :math:`P_0` below σ_0 and at the last point beyond the last span. So for σ(p)
    inside the spans, :math:`p - P(\sigma(p))` is orthogonal to u: the offset of p from
    the curve in the plane of its own span station.
    """

    origin: Vec3 = field(metadata=meta(key="origin_m"))
    direction: Vec3
    spans: tuple[float, ...] = field(metadata=meta(key="spans_m"))
    points: tuple[Vec3, ...] = field(metadata=meta(key="points_m"))

    def __post_init__(self) -> None:
        origin = _vec3(self.origin, "path origin")
        u = _vec3(self.direction, "path direction")
        norm = math.sqrt(sum(c * c for c in u))
        if abs(norm - 1.0) > 1e-6:
            raise SpecError(f"path direction must be a unit vector, got length {norm:.6g}")
        spans = tuple(_finite(s, "path span") for s in self.spans)
        points = tuple(_vec3(p, "path point") for p in self.points)
        if len(spans) < 2 or len(spans) != len(points):
            raise SpecError(
                f"a path needs as many spans as points, at least 2 (got {len(spans)} "
                f"spans and {len(points)} points)"
            )
        if any(b <= a for a, b in itertools.pairwise(spans)):
            raise SpecError("path spans must increase strictly")
        for s, p in zip(spans, points, strict=True):
            along = sum((pc - oc) * uc for pc, oc, uc in zip(p, origin, u, strict=True))
            if abs(along - s) > 1e-6 * max(1.0, abs(s)):
                raise SpecError(f"path point {p} has span coordinate {along:.9g}, expected {s:.9g}")
        object.__setattr__(self, "origin", origin)
        object.__setattr__(self, "direction", u)
        object.__setattr__(self, "spans", spans)
        object.__setattr__(self, "points", points)

    @property
    def offset_lipschitz(self) -> float:
        r"""A Lipschitz constant g of the offset :math:`p \mapsto p - P(\sigma(p))`.

        On piece j the offset's derivative is :math:`I - D_j u^\top` with the slope
        :math:`D_j = (P_{j+1} - P_j)/(\sigma_{j+1} - \sigma_j)` (0 beyond the ends); for
        :math:`\dot p = a u + b`, :math:`b \perp u`, it gives :math:`b - a (D_j - u)`,
        of norm at most :math:`\sqrt{1 + \lVert D_j - u\rVert^2}\,\lVert\dot p\rVert`
        (beyond the ends, where it is :math:`\dot p`, at most 1).
        """
        worst = 0.0
        pieces = itertools.pairwise(zip(self.spans, self.points, strict=True))
        for (s0, p0), (s1, p1) in pieces:
            d = [(b - a) / (s1 - s0) - c for a, b, c in zip(p0, p1, self.direction, strict=True)]
            worst = max(worst, sum(x * x for x in d))
        return math.sqrt(1.0 + worst)


def _as_box(value: Box | tuple[Iterable[float], Iterable[float]]) -> Box:
    if isinstance(value, Box):
        return value
    lo, hi = value
    return Box(_vec3(lo, "box lower corner"), _vec3(hi, "box upper corner"))


def _as_segment(
    value: Segment | tuple[Iterable[float], Iterable[float], float, float],
) -> Segment:
    if isinstance(value, Segment):
        return value
    a, b, ra, rb = value
    return Segment(_vec3(a, "segment start"), _vec3(b, "segment end"), ra, rb)


@dataclass(frozen=True)
class Environment:
    """Named boxes and segments that formulas may refer to.

    Parameters
    ----------
    boxes : mapping name -> Box or (lo, hi)
    segments : mapping name -> Segment or (a, b, ra, rb)
    paths : mapping name -> Path
    """

    boxes: Mapping[str, Box] = field(default_factory=dict, hash=False)
    segments: Mapping[str, Segment] = field(default_factory=dict, hash=False)
    paths: Mapping[str, Path] = field(default_factory=dict, hash=False)

    def __post_init__(self) -> None:
        boxes = {str(k): _as_box(v) for k, v in dict(self.boxes).items()}
        segments = {str(k): _as_segment(v) for k, v in dict(self.segments).items()}
        paths = {str(k): v for k, v in dict(self.paths).items()}
        if not all(isinstance(v, Path) for v in paths.values()):
            raise SpecError("paths must be Path objects")
        object.__setattr__(self, "boxes", MappingProxyType(boxes))
        object.__setattr__(self, "segments", MappingProxyType(segments))
        object.__setattr__(self, "paths", MappingProxyType(paths))

    def path(self, name: str) -> Path:
        """The path of that name."""
        try:
            return self.paths[name]
        except KeyError:
            raise SpecError(f"unknown path region '{name}'") from None

    def box(self, region: str | Box) -> Box:
        """Return ``region`` itself if it is a literal, else the box of that name."""
        if isinstance(region, Box):
            return region
        try:
            return self.boxes[region]
        except KeyError:
            raise SpecError(f"unknown box region '{region}'") from None

    def segment(self, region: str | Segment) -> Segment:
        """Return ``region`` itself if it is a literal, else the segment of that name."""
        if isinstance(region, Segment):
            return region
        try:
            return self.segments[region]
        except KeyError:
            raise SpecError(f"unknown segment region '{region}'") from None
