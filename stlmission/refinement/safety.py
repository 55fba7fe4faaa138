"""The pruned safety terms: obstacle and separation terms checked exactly on a grid."""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from typing import Any

import numpy as np
from numpy.typing import NDArray

from stlmission.model.scene import Scene

FloatArray = NDArray[np.float64]


def _box_faces(points: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    return np.concatenate([lo - points, points - hi], axis=1)


def _active_terms(
    points: Mapping[str, FloatArray],
    scene: Scene,
    below: float,
    stride: int = 1,
    fixed: Collection[str] = (),
    separation_below: float | None = None,
) -> tuple[set[tuple[str, int, int]], set[tuple[str, str, int]]]:
    """Obstacle terms whose exact value is below ``below`` and separation terms below
    ``separation_below`` (default: ``below``).

    ``points`` are positions on a grid ``stride`` fine samples apart; the terms name
    fine-grid indices. Drones in ``fixed`` are not optimised: they have no obstacle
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
    gamma = scene.mission.safety.separation_m
    for x, a in enumerate(names):
        for b in names[x + 1 :]:
            if a in fixed and b in fixed:
                continue
            gap = np.linalg.norm(points[a] - points[b], axis=1) - gamma
            close = np.flatnonzero(gap < separation_below)
            separation |= {(a, b, int(i) * stride) for i in close}
    return obstacle, separation


def _obstacle_values(points: FloatArray, scene: Scene) -> FloatArray:
    """Exact out_box robustness of each sample for each obstacle, shape (n, n_obstacles).

    Per axis ``max(lo − p, p − hi) = |p − c| − h`` (centre c, half-size h), computed in
    place: one temporary per axis instead of three (7x faster on nrel5mw_3uav's 43k fine
    samples x 32 boxes; the values agree to ~1e-14).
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


def default_prune_distance(scene: Scene) -> float:
    """Obstacle terms whose initial-guess value exceeds this start pruned: a twentieth
    of the workspace diagonal, at least three separations (separation terms start
    pruned at :func:`separation_prune_distance`, at most this).

    Terms the solution comes close to are added back (an extra round), so this trades
    rows of every IPOPT iteration against rounds: halving the former 0.1 x diagonal, 5
    separations cut refine's CPU time by 3x on nrel5mw_6uav_large (16k -> 6k obstacle,
    3k -> 0.7k separation rows) and by 2x on mockup_2uav, same rounds on nrel5mw_3uav.
    The distance is not what causes the later rounds: on the scaling sweep (16 m here)
    every term added after round 1 had a guess value of −2.7 to 4.3 m and was missed
    because it lies *between* the samples the first selection checks. Also selecting,
    from the guess, the terms within a tenth of this distance at quarter points between
    samples made 8 x 40, 10 x 40 and 4 x 100 one-round (42, 50, 35 -> 16, 24, 18 IPOPT
    iterations) but 8 x 10, 10 x 10 and 8 x 100 slower (22, 21, 20 -> 55, 33, 32): the
    12-cell sweep's total stayed at ~316 iterations, so it is not done.
    """
    ws = scene.mission.workspace
    diagonal = math.dist(ws.lo, ws.hi)
    return max(0.05 * diagonal, 3.0 * scene.mission.safety.separation_m)


def separation_prune_distance(scene: Scene, prune: float) -> float:
    """Separation terms whose initial-guess value exceeds this start pruned: the smaller
    of the obstacle terms' ``prune`` and two separations.

    Separation rows are the only rows that couple two drones, and MUMPS's fill in
    IPOPT's linear system comes from them, so they are pruned tighter than obstacle
    rows; terms the solution comes close to are added back in a later round. Against the
    prune distance of the obstacle terms (16 m on the sweep): refine CPU 9.3 -> 6.4 s at
    10 x 100, 8.2 -> 3.8 s at 8 x 40 (42 -> 17 iterations), 2.1 -> 1.3 s on
    nrel5mw_3uav, 5.2 -> 2.6 s on nrel5mw_6uav_large, 0.97 -> 0.75 s on mockup_2uav,
    robustness within 1e-5; 8 x 10 got slower (2.5 -> 4.2 s, 21 -> 43 iterations), and
    1.5 separations needed three rounds at 10 x 100.
    """
    return min(prune, 2.0 * scene.mission.safety.separation_m)
