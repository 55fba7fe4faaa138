"""The parametric wind turbine of a mission, as named watertight trimesh parts.

Conventions (consistent with :class:`stlmission.model.mission.Turbine`), world frame z up:

* Tower base centre ``position_m``; the tower is a tapered cylinder (a 48-gon) from
  ``tower_base_radius_m`` at the base to ``tower_top_radius_m`` at the top, which is
  at ``hub_height_m − nacelle_height/2`` above the base (the tower carries the nacelle).
* Rotor axis ``n = (cos yaw, sin yaw, 0)``, pointing from the tower to the hub (upwind).
  Hub centre ``h = position + overhang·n + hub_height·ẑ``. The lateral axis is
  ``l = ẑ × n`` (to the left of ``n``).
* Blade ``i`` (1-based) lies at azimuth ``θ_i = rotor_azimuth_deg + (i−1)·360/B`` in the
  rotor plane, measured from straight down:

      b_i = −cos θ_i · ẑ + sin θ_i · l,

  i.e. ``b_i`` is ``−ẑ`` rotated by ``θ_i`` right-handedly about ``n``: the azimuth grows
  counter-clockwise as seen by an observer upwind, facing the rotor. ``θ = 0`` points the
  blade down along the tower (the parked "Y" for B = 3).
* The blade root (span 0) is on the hub surface, ``h + hub_radius·b_i``; span ``s`` is
  the distance from the root along ``b_i``, up to ``blade_length_m`` at the tip.
* Chord direction ``c_i = n × b_i`` (in the rotor plane): the direction in which blade
  ``i`` moves when the azimuth grows, i.e. when the rotor turns counter-clockwise seen
  from upwind. The ``rotation`` of the turbine decides which edge leads: the leading
  edge is the one that moves first, so its outward normal is ``σ·c_i`` with ``σ = −1``
  for ``rotation: clockwise`` (the default; utility turbines such as the NREL 5-MW and
  the IEA 15-MW turn clockwise seen from upwind) and ``σ = +1`` for
  ``counterclockwise``. Blade sides and their outward normals: ``leading`` = σ·c_i,
  ``trailing`` = −σ·c_i, ``pressure`` = +n (upwind face), ``suction`` = −n (the face
  towards the tower). Example: yaw 180° (rotor facing −x), blade 1 pointing down,
  clockwise: the leading edge faces +y.
* Blade cross-section at span s: an ellipse with semi-axes ``chord(s)/2`` along ``c_i``
  and ``thickness_ratio·chord(s)/2`` along ``n``, as a 32-gon whose vertices include the
  four apexes (±c, ±n), so each side's extreme surface line is a mesh edge line.
  Planform: chord piecewise linear, root chord at s = 0, ``blade_max_chord_m`` at
  ``blade_max_chord_span_m``, tip chord at ``blade_length_m`` (a flat tip cap).
* Nacelle: a box ``nacelle_size_m = (length along n, width along l, height)`` centred on
  the rotor axis at hub height, whose front face is half a hub radius behind the hub
  centre, so it lies mostly behind the hub (over the tower top) and overlaps the hub.
* Hub: an icosphere (vertices on the sphere of radius ``hub_radius_m``).

Every part is a closed, outward-oriented (positive volume) triangle mesh. Parts touch or
overlap; they are not merged by a boolean union.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.kernel.errors import GeometryError
from stlmission.model.mission import Turbine

#: Polygon vertex counts (blade: a multiple of 4 so the four apexes are vertices).
TOWER_SEGMENTS = 48
BLADE_SEGMENTS = 32
SIDES = ("leading", "trailing", "pressure", "suction")
_Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class RotorFrame:
    """Unit vectors and points of the parametric rotor (see the module docstring)."""

    axis: np.ndarray
    lateral: np.ndarray
    hub_centre: np.ndarray
    blade_directions: tuple[np.ndarray, ...]


def rotor_frame(turbine: Turbine) -> RotorFrame:
    """The rotor axis ``n``, lateral axis ``l = ẑ × n``, hub centre and blade directions."""
    yaw = math.radians(turbine.yaw_deg)
    n = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    lateral = np.cross(_Z, n)
    hub = np.asarray(turbine.position_m, float) + turbine.overhang_m * n
    hub = hub + turbine.hub_height_m * _Z
    dirs = []
    for i in range(turbine.blade_count):
        theta = math.radians(turbine.rotor_azimuth_deg + i * 360.0 / turbine.blade_count)
        dirs.append(-math.cos(theta) * _Z + math.sin(theta) * lateral)
    return RotorFrame(n, lateral, hub, tuple(dirs))


def rotation_sign(rotation: str) -> float:
    """σ of the module docstring: +1 when the rotor turns counter-clockwise seen from
    upwind (the azimuth grows), −1 when it turns clockwise."""
    if rotation not in ("clockwise", "counterclockwise"):
        raise ValueError("Expected rotation in ('clockwise', 'counterclockwise').")
    return 1.0 if rotation == "counterclockwise" else -1.0


def side_normal(
    rotor_axis: np.ndarray,
    blade_direction: np.ndarray,
    side: str,
    rotation: str = "clockwise",
) -> np.ndarray:
    """Outward unit normal of a blade side: leading σ·c, trailing −σ·c, pressure +n,
    suction −n, with ``c = n × b``, ``n`` made orthogonal to ``b`` and σ
    (:func:`rotation_sign`) from the rotor's sense of rotation seen from upwind."""
    b = blade_direction / np.linalg.norm(blade_direction)
    n = rotor_axis - np.dot(rotor_axis, b) * b
    n = n / np.linalg.norm(n)
    motion = rotation_sign(rotation) * np.cross(n, b)
    normals = {"leading": motion, "trailing": -motion, "pressure": n, "suction": -n}
    return normals[side]


def blade_chord(turbine: Turbine, span_m: float) -> float:
    """Chord at ``span_m`` from the root (piecewise linear planform)."""
    s_max, length = turbine.blade_max_chord_span_m, turbine.blade_length_m
    if span_m <= s_max:
        w = span_m / s_max
        return (1 - w) * turbine.blade_root_chord_m + w * turbine.blade_max_chord_m
    w = (span_m - s_max) / (length - s_max)
    return (1 - w) * turbine.blade_max_chord_m + w * turbine.blade_tip_chord_m


def _loft(rings: list[np.ndarray]) -> trimesh.Trimesh:
    """A closed tube through ``rings`` (each (K, 3), counter-clockwise about the tube's
    direction), capped by a fan at each end."""
    k = len(rings[0])
    verts = np.vstack([*rings, rings[0].mean(axis=0), rings[-1].mean(axis=0)])
    faces = []
    idx = np.arange(k)
    nxt = (idx + 1) % k
    for j in range(len(rings) - 1):
        a, b = j * k + idx, (j + 1) * k + idx
        an, bn = j * k + nxt, (j + 1) * k + nxt
        faces.append(np.column_stack([a, an, bn]))
        faces.append(np.column_stack([a, bn, b]))
    start, end = len(verts) - 2, len(verts) - 1
    last = (len(rings) - 1) * k
    faces.append(np.column_stack([np.full(k, start), nxt, idx]))
    faces.append(np.column_stack([np.full(k, end), last + idx, last + nxt]))
    mesh = trimesh.Trimesh(verts, np.vstack(faces), process=False)
    if mesh.volume < 0:
        mesh.invert()
    return mesh


def _tower(turbine: Turbine) -> trimesh.Trimesh:
    height = turbine.hub_height_m - turbine.nacelle_size_m[2] / 2
    if height <= 0:
        raise GeometryError(
            "structure.turbine.nacelle_size_m: expected a nacelle height below "
            f"2·hub_height_m = {2 * turbine.hub_height_m:g} m"
        )
    phi = 2 * np.pi * np.arange(TOWER_SEGMENTS) / TOWER_SEGMENTS
    circle = np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])
    base = np.asarray(turbine.position_m, float)
    rings = [
        base + turbine.tower_base_radius_m * circle,
        base + turbine.tower_top_radius_m * circle + height * _Z,
    ]
    return _loft(rings)


def _nacelle(turbine: Turbine, frame: RotorFrame) -> trimesh.Trimesh:
    length, width, height = turbine.nacelle_size_m
    front = turbine.overhang_m - 0.5 * turbine.hub_radius_m
    centre = np.asarray(turbine.position_m, float) + (front - length / 2) * frame.axis
    centre = centre + turbine.hub_height_m * _Z
    transform = np.eye(4)
    transform[:3, 0], transform[:3, 1], transform[:3, 2] = frame.axis, frame.lateral, _Z
    transform[:3, 3] = centre
    return trimesh.creation.box(extents=(length, width, height), transform=transform)


def _hub(turbine: Turbine, frame: RotorFrame) -> trimesh.Trimesh:
    hub = trimesh.creation.icosphere(subdivisions=2, radius=turbine.hub_radius_m)
    hub.apply_translation(frame.hub_centre)
    return hub


def _blade(turbine: Turbine, frame: RotorFrame, index: int) -> trimesh.Trimesh:
    b = frame.blade_directions[index]
    n = frame.axis
    c = np.cross(n, b)
    root = frame.hub_centre + turbine.hub_radius_m * b
    phi = 2 * np.pi * np.arange(BLADE_SEGMENTS) / BLADE_SEGMENTS
    cos, sin = np.cos(phi), np.sin(phi)
    # The four apexes must be exact: cos/sin of multiples of pi/2 are not exactly 0/±1.
    quarter = BLADE_SEGMENTS // 4
    cos[::quarter] = np.round(cos[::quarter])
    sin[::quarter] = np.round(sin[::quarter])
    rings = []
    for span in (0.0, turbine.blade_max_chord_span_m, turbine.blade_length_m):
        half = blade_chord(turbine, span) / 2
        ring = (
            root
            + span * b
            + np.outer(half * cos, c)
            + np.outer(turbine.blade_thickness_ratio * half * sin, n)
        )
        rings.append(ring)
    return _loft(rings)


def turbine_parts(turbine: Turbine) -> dict[str, trimesh.Trimesh]:
    """The turbine as named parts: ``tower``, ``nacelle``, ``hub``, ``blade_1..blade_B``.

    Each part is a closed, outward-oriented mesh in world coordinates (metres).
    """
    frame = rotor_frame(turbine)
    parts = {
        "tower": _tower(turbine),
        "nacelle": _nacelle(turbine, frame),
        "hub": _hub(turbine, frame),
    }
    for i in range(turbine.blade_count):
        parts[f"blade_{i + 1}"] = _blade(turbine, frame, i)
    return parts


def turbine_scene(turbine: Turbine) -> trimesh.Scene:
    """The parts of :func:`turbine_parts` in a ``trimesh.Scene``, one named node each."""
    scene = trimesh.Scene()
    for name, mesh in turbine_parts(turbine).items():
        scene.add_geometry(mesh, geom_name=name, node_name=name)
    return scene
