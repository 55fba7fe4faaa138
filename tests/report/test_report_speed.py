"""The report's faster distance checks give what the plain computations give, bit for bit:
the pruned obstacle check, the many-box signed distance and the mesh lower bounds."""

from __future__ import annotations

from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from stlmission.geometry.clearance import _lower_bounds
from stlmission.report.checks import _obstacles, box_signed_distance, boxes_signed_distance


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


def _boxes(rng: np.random.Generator, m: int) -> tuple[np.ndarray, np.ndarray]:
    lo = rng.uniform(-30.0, 30.0, (m, 3))
    return lo, lo + rng.uniform(0.5, 8.0, (m, 3))


def test_many_box_distance_has_the_single_box_bits() -> None:
    rng = np.random.default_rng(1)
    p = rng.uniform(-40.0, 40.0, (2000, 3))
    lo, hi = _boxes(rng, 17)
    p[:5] = 0.5 * (lo[:5] + hi[:5])  # some points inside a box
    many = boxes_signed_distance(p, lo, hi)
    for j in range(len(lo)):
        np.testing.assert_array_equal(
            _bits(many[:, j]), _bits(box_signed_distance(p, lo[j], hi[j]))
        )


def _reference(obstacles: list[Any], drones: dict[str, Any]) -> tuple[float, int, str, str]:
    """The obstacle check as it was: every pair, in order, strictly smaller wins."""
    best: tuple[float, int, str, str] | None = None
    for name, s in drones.items():
        for o in obstacles:
            dist = box_signed_distance(s.p, o.lo, o.hi)
            k = int(dist.argmin())
            if best is None or dist[k] < best[0]:
                best = (float(dist[k]), k, name, o.name)
    assert best is not None
    return best


def _walk(rng: np.random.Generator, n: int) -> np.ndarray:
    return np.cumsum(rng.normal(0.0, 0.05, (n, 3)), axis=0) + rng.uniform(-20.0, 20.0, 3)


@pytest.mark.parametrize("seed", range(6))
def test_pruned_obstacle_check_equals_every_pair(seed: int) -> None:
    rng = np.random.default_rng(seed)
    lo, hi = _boxes(rng, 25)
    obstacles = [
        SimpleNamespace(name=f"box_{j}", lo=tuple(lo[j]), hi=tuple(hi[j])) for j in range(25)
    ]
    if seed % 2:  # a duplicate box: the first of the tie must win
        obstacles.insert(3, SimpleNamespace(name="twin", lo=obstacles[7].lo, hi=obstacles[7].hi))
    drones = {f"uav{i}": SimpleNamespace(p=_walk(rng, 3001)) for i in range(3)}
    if seed % 3 == 0:  # hovering: the same position at many samples, the first must win
        drones["uav1"].p[100:400] = drones["uav1"].p[100]
    fine = SimpleNamespace(drones=drones, t=np.arange(3001) * 0.01)
    plan = SimpleNamespace(scene=SimpleNamespace(obstacles=obstacles))
    check = _obstacles(plan, fine)  # type: ignore[arg-type]
    value, k, drone, obstacle = _reference(obstacles, drones)
    assert check.min_m == value
    assert check.time_s == float(fine.t[k])
    assert check.drones == (drone,) and check.against == obstacle


def _plain_lower_bounds(points: np.ndarray, los: np.ndarray, his: np.ndarray) -> np.ndarray:
    total = np.zeros((len(points), len(los)))
    for j in range(3):
        col = points[:, j : j + 1]
        gap = np.maximum(np.maximum(los[:, j] - col, col - his[:, j]), 0.0)
        total += gap * gap
    return np.sqrt(total.min(axis=1))


@pytest.mark.parametrize(("points", "leaves"), [(5000, 128), (37, 300), (1, 1)])
def test_mesh_lower_bounds_have_the_plain_bits(points: int, leaves: int) -> None:
    rng = np.random.default_rng(points)
    p = rng.uniform(-50.0, 50.0, (points, 3))
    los, his = _boxes(rng, leaves)
    np.testing.assert_array_equal(
        _bits(_lower_bounds(p, los, his)), _bits(_plain_lower_bounds(p, los, his))
    )
