"""The pruned safety terms: obstacle and separation terms checked exactly on a grid."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.model.mission import Mission
from stlmission.model.scene import Scene

FloatArray = NDArray[np.float64]


def _box_faces(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    return np.concatenate([lo - points, points - hi], axis=1)


def _active_terms(
    points: Mapping[str, FloatArray],
    scene: Scene,
    separations: Mapping[frozenset[str], float],
    below: float,
    stride: int = 1,
    fixed: Collection[str] = (),
    separation_below: float | None = None,
) -> tuple[set[tuple[str, int, int]], set[tuple[str, str, int]]]:
    """Obstacle terms whose exact value is below ``below`` and separation terms below
    ``separation_below`` (default: ``below``).

    ``points`` are positions on a grid ``stride`` fine samples apart; the terms name
    fine-grid indices. ``separations`` are the spec's separation clauses
    (:meth:`~stlmission.spec.MissionSpec.separations`): a pair's term is
    ‖p_a − p_b‖ − r. Drones in ``fixed`` are not optimised: they have no obstacle
    terms, and no separation term between two of them (no variable could change it).
    """
    if separation_below is None:
        separation_below = below
    obstacle: set[tuple[str, int, int]] = set()
    for name, p in points.items():
        if not scene.obstacles:
            break
        if name in fixed:
            continue
        rows, cols = np.nonzero(_obstacle_values(p, scene) < below)
        obstacle |= {(name, int(o), int(i) * stride) for i, o in zip(rows, cols)}
    separation: set[tuple[str, str, int]] = set()
    names = list(points)
    for x, a in enumerate(names):
        for b in names[x + 1 :]:
            bound = separations.get(frozenset((a, b)))
            if bound is None or (a in fixed and b in fixed):
                continue
            gap = np.linalg.norm(points[a] - points[b], axis=1) - bound
            close = np.flatnonzero(gap < separation_below)
            separation |= {(a, b, int(i) * stride) for i in close}
    return obstacle, separation


def _obstacle_values(points: FloatArray, scene: Scene) -> FloatArray:
    """Exact out_box robustness of each sample for each obstacle, shape (n, n_obstacles).

    Per axis ``max(lo − p, p − hi) = |p − c| − h`` (centre c, half-size h), computed in
    place: one temporary per axis instead of three.
    """
    lo = np.array([box.lo for box in scene.obstacles], dtype=float)
    hi = np.array([box.hi for box in scene.obstacles], dtype=float)
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0
    values = np.empty((points.shape[0], len(scene.obstacles)))
    axis = np.empty_like(values)
    for j in range(3):
        target = values if j == 0 else axis
        np.subtract(points[:, j : j + 1], centre[:, j], out=target)
        np.abs(target, out=target)
        target -= half[:, j]
        if j > 0:
            np.maximum(values, axis, out=values)
    return values


def _workspace_terms(
    points: Mapping[str, FloatArray], lo: Any, hi: Any, below: float
) -> set[tuple[str, int, int]]:
    """Workspace terms ``(drone, face, sample)`` whose exact value is below ``below``.

    Faces 0..2 are the lower walls (value ``p_j − lo_j``), 3..5 the upper ones
    (``hi_j − p_j``); ``points`` are positions on the sample grid.
    """
    terms: set[tuple[str, int, int]] = set()
    lo, hi = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    for name, p in points.items():
        rows, faces = np.nonzero(np.concatenate([p - lo, hi - p], axis=1) < below)
        terms |= {(name, int(f), int(i)) for i, f in zip(rows, faces)}
    return terms


def _tight_face_changes(
    before: Mapping[tuple[str, int, int], int],
    after: Mapping[tuple[str, int, int], int],
    fine: Mapping[str, FloatArray],
    scene: Scene,
    r: float,
) -> int:
    """How many obstacle terms changed face while their old face's row was tight at the
    solution (``fine``, fine-grid positions; ``r`` its epigraph value).

    A row is tight when its value is within ``max(1e-3, 0.01 |r|)`` of r. Re-selecting a
    face only relaxes its row (the new face is cleared by more), and relaxing rows that
    are inactive at a solution leaves it a KKT point of the new NLP, so a re-solve then
    stays where it is: IPOPT's complementarity ``slack x multiplier`` is at most about
    its tolerance (1e-6), so a row with a slack of 1e-3 or more carries a multiplier of
    1e-3 or less. New terms (in ``after`` only) are not counted: they come with a round
    of their own.
    """
    tolerance = max(1e-3, 0.01 * abs(r))
    by_drone: dict[str, list[tuple[int, int, int]]] = {}
    for (name, o, i), face in before.items():
        if after.get((name, o, i), face) != face:
            by_drone.setdefault(name, []).append((o, i, face))
    lo = np.array([box.lo for box in scene.obstacles], dtype=float).reshape(-1, 3)
    hi = np.array([box.hi for box in scene.obstacles], dtype=float).reshape(-1, 3)
    tight = 0
    for name, changes in by_drone.items():
        boxes, samples, faces = (np.array(column, dtype=int) for column in zip(*changes))
        axis = faces % 3
        p = fine[name][samples, axis]
        value = np.where(faces < 3, lo[boxes, axis] - p, p - hi[boxes, axis])
        tight += int(np.count_nonzero(value < r + tolerance))
    return tight


def _widen(terms: set[Any], n_samples: int, width: int) -> set[Any]:
    """Add each term's neighbouring samples: the solution moves between rounds."""
    out = set()
    for term in terms:
        *key, i = term
        for j in range(max(0, i - width), min(n_samples, i + width + 1)):
            out.add((*key, j))
    return out


def two_separations(mission: Mission) -> float:
    """The prune rule of separation terms: they start pruned beyond two separations
    (:func:`separation_prune_distance`), and no replan prunes obstacle terms closer
    (:func:`stlmission.replanning.whole.refine_settings`)."""
    return 2.0 * mission.safety.separation_m


def default_prune_distance(scene: Scene) -> float:
    """Obstacle terms whose initial-guess value exceeds this start pruned: a twentieth
    of the workspace diagonal, at least three separations. Terms the solution comes
    close to are added back in a later round; the measurements behind the numbers are in
    ``docs/decisions/refine-prune.md``."""
    ws = scene.mission.workspace
    diagonal = math.dist(ws.lo, ws.hi)
    return max(0.05 * diagonal, 3.0 * scene.mission.safety.separation_m)


def separation_prune_distance(scene: Scene, prune: float) -> float:
    """Separation terms whose initial-guess value exceeds this start pruned: the smaller
    of the obstacle terms' ``prune`` and :func:`two_separations`. Separation rows are the
    only rows coupling two drones and the source of MUMPS's fill in IPOPT's linear
    system, so they are pruned tighter (``docs/decisions/refine-prune.md``)."""
    return min(prune, two_separations(scene.mission))
