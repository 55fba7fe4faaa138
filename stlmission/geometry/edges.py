"""Which edge of a meshed blade is its leading edge: the blunt nose, found geometrically.

An airfoil has a rounded, blunt nose (the leading edge) and a sharp trailing edge. On a
section of the blade at span s (the plane through ``A(s) = root + s·b`` normal to the
blade axis ``b``), let ``e`` be the section's principal in-plane direction (its chord
line, whatever the local twist) and ``t = (x − A(s))·e`` the coordinate along it, from
``t_min`` to ``t_max`` (chord ``L = t_max − t_min``). The *thickness near an end* is the
width of the section polygon, measured across ``e``, on the line ``t = t_max − f·L``
(resp. ``t_min + f·L``) with ``f = NOSE_FRACTION``. The nose end is the end whose
thickness is at least ``BLUNT_RATIO`` times the other's; a section where neither end is
(an ellipse, a round root) does not vote.

The blade's nose faces ``+c`` or ``−c`` (``c = n × b``, the direction of growing azimuth,
see :mod:`stlmission.geometry.turbine`) by the sign of ``e_nose·c``, by a majority of the
voting stations. A rotor turning with sense σ has its leading edge towards ``σ·c``; a
nose on the other side means the declared rotation (or the mesh) is wrong, which
:func:`check_leading_edges` reports as an error naming the blade.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlmission.geometry.structure_model import BladeGeometry
from stlmission.geometry.turbine import rotation_sign
from stlmission.kernel.errors import GeometryError

#: Distance from each chord end, as a fraction of the chord, where thickness is measured.
NOSE_FRACTION = 0.05
#: How many times thicker than the other end the nose must be for a station to vote.
BLUNT_RATIO = 1.5
#: Span stations (fractions of the blade length) that vote.
STATIONS = tuple(np.linspace(0.3, 0.9, 7))


@dataclass(frozen=True)
class NoseVotes:
    """The stations' votes on which way a blade's blunt nose faces.

    ``towards_c`` and ``away_from_c`` count the stations whose nose faces ``+c`` and
    ``−c`` (``c = n × b``); ``undecided`` those with two ends of similar thickness.
    """

    blade: int
    towards_c: int
    away_from_c: int
    undecided: int

    @property
    def nose_sign(self) -> float:
        """+1 (nose towards +c), −1 (towards −c) or 0 (no majority)."""
        if self.towards_c > self.away_from_c:
            return 1.0
        if self.away_from_c > self.towards_c:
            return -1.0
        return 0.0


def _width_at(points_2d: np.ndarray, edges: np.ndarray, t: float) -> float:
    """Width across ``e`` of the polygon (segments ``edges`` of 2-D points, coordinates
    (t, w)) on the line ``t = const``: the spread of its crossings."""
    a, b = points_2d[edges[:, 0]], points_2d[edges[:, 1]]
    crosses = (a[:, 0] - t) * (b[:, 0] - t) <= 0
    crosses &= a[:, 0] != b[:, 0]
    if not np.any(crosses):
        return 0.0
    a, b = a[crosses], b[crosses]
    w = (t - a[:, 0]) / (b[:, 0] - a[:, 0])
    cross_w = a[:, 1] + w * (b[:, 1] - a[:, 1])
    return float(cross_w.max() - cross_w.min())


def section_nose(blade: BladeGeometry, span_m: float, chord_dir: np.ndarray) -> float:
    """+1 if the section's blunt nose faces ``chord_dir``, −1 if away, 0 if undecided."""
    from trimesh.intersections import mesh_plane

    origin = blade.root + span_m * blade.direction
    segments = mesh_plane(blade.mesh, blade.direction, origin)
    if len(segments) < 3:
        return 0.0
    pts = segments.reshape(-1, 3) - origin
    edges = np.arange(len(pts)).reshape(-1, 2)
    # In-plane principal direction: the chord line of the (twisted) section.
    inplane = pts - np.outer(pts @ blade.direction, blade.direction)
    centred = inplane - inplane.mean(axis=0)
    e = np.linalg.svd(centred, full_matrices=False)[2][0]
    e = e - (e @ blade.direction) * blade.direction
    e /= np.linalg.norm(e)
    across = np.cross(blade.direction, e)
    coords = np.column_stack([inplane @ e, inplane @ across])
    t_min, t_max = float(coords[:, 0].min()), float(coords[:, 0].max())
    chord = t_max - t_min
    if chord <= 0:
        return 0.0
    near_max = _width_at(coords, edges, t_max - NOSE_FRACTION * chord)
    near_min = _width_at(coords, edges, t_min + NOSE_FRACTION * chord)
    facing = 1.0 if float(e @ chord_dir) >= 0 else -1.0
    if near_max >= BLUNT_RATIO * near_min and near_max > 0:
        return facing
    if near_min >= BLUNT_RATIO * near_max and near_min > 0:
        return -facing
    return 0.0


def nose_votes(blade: BladeGeometry, rotor_axis: np.ndarray) -> NoseVotes:
    """The stations' votes on whether the blade's blunt nose faces ``c = n × b``."""
    b = blade.direction
    n = rotor_axis - (rotor_axis @ b) * b
    c = np.cross(n / np.linalg.norm(n), b)
    votes = [section_nose(blade, float(f) * blade.length, c) for f in STATIONS]
    return NoseVotes(
        blade.number,
        sum(1 for v in votes if v > 0),
        sum(1 for v in votes if v < 0),
        sum(1 for v in votes if v == 0),
    )


def check_leading_edges(
    blades: tuple[BladeGeometry, ...], rotor_axis: np.ndarray, rotation: str, label: str
) -> tuple[NoseVotes, ...]:
    """Check that every blade's blunt nose leads in the declared ``rotation``.

    Blades whose sections are symmetric (no station votes, e.g. elliptic sections) pass:
    their geometry cannot tell. Raises :class:`GeometryError` when a blade's nose faces
    the trailing side of the declared rotation.
    """
    sigma = rotation_sign(rotation)
    results = tuple(nose_votes(blade, rotor_axis) for blade in blades)
    for votes in results:
        if votes.nose_sign * sigma < 0:
            other = "counterclockwise" if rotation == "clockwise" else "clockwise"
            decided = votes.towards_c + votes.away_from_c
            against = votes.towards_c if sigma < 0 else votes.away_from_c
            raise GeometryError(
                f"structure.mesh.rotation: {label}: the rotor is declared {rotation} "
                f"(seen from upwind), but the blunt nose (leading edge) of blade "
                f"{votes.blade} faces the way it would lead turning {other} "
                f"({against} of {decided} sections); set rotation: {other}, or check "
                "that the mesh is not mirrored"
            )
    return results
