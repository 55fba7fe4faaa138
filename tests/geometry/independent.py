"""An independent check of a task's standoff, clearance and view, and of a plan, on the mesh.

Written apart from :mod:`stlmission.geometry.views`: every distance is trimesh's own
:func:`trimesh.proximity.closest_point` on the part meshes, every view trimesh's ray
test, and no stlmission sampling or bound is reused. The part meshes come from
:func:`stlmission.geometry.load_structure` (the parametric builder or the segmented
file: what the planner plans around, pose included).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from stlmission.geometry import load_structure
from stlmission.model.mission import Mission


def parts(mission: Mission) -> dict[str, trimesh.Trimesh]:
    return dict(load_structure(mission).parts)


def distance(mesh: trimesh.Trimesh, points: np.ndarray, chunk: int = 64) -> np.ndarray:
    """trimesh's distance from each point to the mesh surface (in chunks: far from a
    large mesh, trimesh's candidate faces per point exceed its memory limit)."""
    points = np.asarray(points, float)
    parts = [
        trimesh.proximity.closest_point(mesh, points[i : i + chunk])[1]
        for i in range(0, len(points), chunk)
    ]
    result: np.ndarray = np.concatenate(parts) if parts else np.zeros(0)
    return result


def box_points(lo: np.ndarray, hi: np.ndarray, n: int = 11) -> np.ndarray:
    axes = [np.linspace(a, b, n) for a, b in zip(lo, hi)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)


def view_blocked(meshes: dict[str, trimesh.Trimesh], own: str, origin: np.ndarray) -> str | None:
    """The part other than ``own`` crossed by the segment from ``origin`` to the nearest
    point of ``own``; ``None`` when the view is free."""
    target = trimesh.proximity.closest_point(meshes[own], origin[None, :])[0][0]
    ray = target - origin
    length = float(np.linalg.norm(ray))
    for name, mesh in meshes.items():
        if name == own:
            continue
        hits, _, _ = mesh.ray.intersects_location(origin[None, :], (ray / length)[None, :])
        if any(np.linalg.norm(h - origin) < length - 1e-6 for h in hits):
            return name
    return None


@dataclass(frozen=True)
class PlanCheck:
    """Measured on a plan at ``rate_hz``: the smallest distance of any drone to each
    part (less the Lipschitz slack between samples), and during each task window the
    range of the distance to the inspected part and the parts blocking the view."""

    nearest: dict[str, float]
    standoff: dict[str, tuple[float, float]]
    blocked: dict[str, set[str]]


def check_plan(
    plan: object, meshes: dict[str, trimesh.Trimesh], rate_hz: float = 10.0
) -> PlanCheck:
    nearest = {name: np.inf for name in meshes}
    standoff: dict[str, tuple[float, float]] = {}
    blocked: dict[str, set[str]] = {}
    for d in plan.drones:  # type: ignore[attr-defined]
        w = d.waypoints
        t = np.arange(w.start_time_s, w.end_time_s + 1e-9, 1.0 / rate_hz)
        s = w.evaluate(t)
        slack = 0.5 * float(np.linalg.norm(s.v, axis=1).max()) / rate_hz
        for name, mesh in meshes.items():
            nearest[name] = min(nearest[name], float(distance(mesh, s.p).min()) - slack)
        for win in plan.windows:  # type: ignore[attr-defined]
            if win.drone != d.name:
                continue
            inside = (t >= win.start_s - 1e-9) & (t <= win.end_s + 1e-9)
            own = "tower" if win.kind == "pylon" else _blade_of(plan, win.task)
            dist = distance(meshes[own], s.p[inside])
            standoff[win.task] = (float(dist.min()), float(dist.max()))
            views = {view_blocked(meshes, own, p) for p in s.p[inside][:: max(1, int(rate_hz))]}
            blocked[win.task] = {v for v in views if v is not None}
    return PlanCheck(nearest, standoff, blocked)


def _blade_of(plan: object, task: str) -> str:
    scan = next(s for s in plan.scene.scans if s.name == task)  # type: ignore[attr-defined]
    return f"blade_{scan.blade}"
