"""The independent checks on the fine (100 Hz) re-sampling of a plan: limits, dynamics
residual, separation, obstacle boxes, workspace and structure clearance.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stlmission.kernel._files import read_input_bytes
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import GeometryError
from stlmission.maths.dynamics import VELOCITY_GAIN
from stlmission.model.plan import FineSamples, Plan
from stlmission.report.results import DistanceCheck, DynamicsCheck, _vec

if TYPE_CHECKING:
    import trimesh


#: Relative and absolute tolerances of the velocity/acceleration limit checks.
LIMIT_RTOL = 1e-6
LIMIT_ATOL = 1e-9
#: Largest waypoint dynamics residual |v_{k+1} − v_k − (15/8)Δ_k/T| accepted (m/s).
CONTINUITY_TOL_MPS = 1e-6


def _within(value: float, limit: float) -> bool:
    return value <= limit * (1.0 + LIMIT_RTOL) + LIMIT_ATOL


def _dynamics_checks(plan: Plan, fine: FineSamples) -> tuple[DynamicsCheck, ...]:
    checks = []
    for d in plan.drones:
        s = fine.drones[d.name]
        w = d.waypoints
        abs_v, abs_a = np.abs(s.v), np.abs(s.a)
        iv, ia = abs_v.argmax(axis=0), abs_a.argmax(axis=0)
        peak_v, peak_a = abs_v.max(axis=0), abs_a.max(axis=0)
        exact_v, exact_a = w.peak_abs_velocity(), w.peak_abs_acceleration()
        # Segment k is evaluated from v_k and Δ_k alone, so its end velocity is
        # v_k + (15/8)Δ_k/T whatever v_{k+1} says; include it in case they disagree.
        end_v = np.abs(w.velocities[:-1] + VELOCITY_GAIN * w.deltas / w.segment_time_s)
        worst_v = np.maximum(np.maximum(peak_v, exact_v), end_v.max(axis=0))
        worst_a = np.maximum(peak_a, exact_a)
        residual = w.dynamics_residual()
        vmax, amax = d.limits.max_velocity_mps, d.limits.max_acceleration_mps2
        passed = (
            all(_within(float(worst_v[j]), vmax[j]) for j in range(3))
            and all(_within(float(worst_a[j]), amax[j]) for j in range(3))
            and residual <= CONTINUITY_TOL_MPS
        )
        checks.append(
            DynamicsCheck(
                drone=d.name,
                passed=passed,
                max_velocity_mps=_vec(vmax),
                peak_velocity_mps=_vec(peak_v),
                peak_velocity_time_s=_vec(fine.t[iv]),
                exact_peak_velocity_mps=_vec(exact_v),
                max_acceleration_mps2=_vec(amax),
                peak_acceleration_mps2=_vec(peak_a),
                peak_acceleration_time_s=_vec(fine.t[ia]),
                exact_peak_acceleration_mps2=_vec(exact_a),
                continuity_residual_mps=residual,
            )
        )
    return tuple(checks)


def box_signed_distance(p: FloatArray, lo: Sequence[float], hi: Sequence[float]) -> FloatArray:
    """Euclidean signed distance from points ``p`` (n, 3) to a box: < 0 inside."""
    lo_a, hi_a = np.asarray(lo, dtype=float), np.asarray(hi, dtype=float)
    centre, half = 0.5 * (lo_a + hi_a), 0.5 * (hi_a - lo_a)
    q = np.abs(p - centre) - half
    outside = np.linalg.norm(np.maximum(q, 0.0), axis=1)
    inside = np.minimum(q.max(axis=1), 0.0)
    result: FloatArray = outside + inside
    return result


def _separation(plan: Plan, fine: FineSamples) -> DistanceCheck:
    required = plan.scene.mission.safety.separation_m
    best: tuple[float, int, tuple[str, ...]] | None = None
    names = [d.name for d in plan.drones]
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            dist = np.linalg.norm(fine.drones[a].p - fine.drones[b].p, axis=1)
            k = int(dist.argmin())
            if best is None or dist[k] < best[0]:
                best = (float(dist[k]), k, (a, b))
    if best is None:
        return DistanceCheck("separation", True, None, required, None, (), None)
    value, k, pair = best
    return DistanceCheck(
        "separation", _within(required, value), value, required, float(fine.t[k]), pair, None
    )


def boxes_signed_distance(p: FloatArray, lo: FloatArray, hi: FloatArray) -> FloatArray:
    """:func:`box_signed_distance` of points ``p`` (n, 3) to each of the boxes ``lo``,
    ``hi`` (m, 3) at once, shape (n, m).

    Axis by axis on (n, m) arrays, with the operations of the single-box version in its
    order (the norm's sum of three squares left to right, as numpy's reduction adds
    them), so each element has the same bits as :func:`box_signed_distance`'s (a test
    checks it).
    """
    centre, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    q = [np.abs(p[:, j : j + 1] - centre[None, :, j]) - half[None, :, j] for j in range(3)]
    out = [np.maximum(qj, 0.0) for qj in q]
    outside = np.sqrt(out[0] * out[0] + out[1] * out[1] + out[2] * out[2])
    inside = np.minimum(np.maximum(np.maximum(q[0], q[1]), q[2]), 0.0)
    result: FloatArray = outside + inside
    return result


#: Samples per coarse point of the obstacle check's lower bounds.
_COARSE = 16
#: Absolute slack (m) on those bounds, far above their float round-off.
_BOUND_SLACK = 1e-6


def _obstacles(plan: Plan, fine: FineSamples) -> DistanceCheck:
    """The smallest signed distance of any drone's fine samples to any obstacle box.

    Exactly the minimum (and the first drone, obstacle and sample reaching it) of the
    signed distances of every sample to every box, computed only for the (drone, box)
    pairs that can reach it: the distance is 1-Lipschitz, so a box is skipped when its
    distance at every 16th sample, less how far the samples stray from those, is above a
    distance already found. Skipped pairs are strictly farther than the minimum, so the
    first pair reaching it (in drone, then obstacle order) is the same as without.
    """
    obstacles = plan.scene.obstacles
    lo = np.asarray([o.lo for o in obstacles], dtype=float).reshape(-1, 3)
    hi = np.asarray([o.hi for o in obstacles], dtype=float).reshape(-1, 3)
    lower: dict[str, FloatArray] = {}
    upper = math.inf
    for name, s in fine.drones.items():
        n = len(s.p)
        owner = np.arange(n) // _COARSE
        coarse = s.p[::_COARSE]
        stray = np.zeros(len(coarse))
        np.maximum.at(stray, owner, np.linalg.norm(s.p - coarse[owner], axis=1))
        dist = boxes_signed_distance(coarse, lo, hi)  # (coarse, boxes)
        lower[name] = (dist - stray[:, None]).min(axis=0) - _BOUND_SLACK
        upper = min(upper, float(dist.min())) if dist.size else upper
    best: tuple[float, int, str, str] | None = None
    for name, s in fine.drones.items():
        for o, bound in zip(obstacles, lower[name].tolist()):
            if bound > upper:
                continue
            dist = box_signed_distance(s.p, o.lo, o.hi)
            k = int(dist.argmin())
            if best is None or dist[k] < best[0]:
                best = (float(dist[k]), k, name, o.name)
    if best is None:
        return DistanceCheck("obstacles", True, None, 0.0, None, (), None)
    value, k, drone, obstacle = best
    return DistanceCheck(
        "obstacles", value >= 0.0, value, 0.0, float(fine.t[k]), (drone,), obstacle
    )


def _workspace(plan: Plan, fine: FineSamples) -> DistanceCheck:
    ws = plan.scene.mission.workspace
    best: tuple[float, int, str] | None = None
    for name, s in fine.drones.items():
        margin = -box_signed_distance(s.p, ws.lo, ws.hi)
        k = int(margin.argmin())
        if best is None or margin[k] < best[0]:
            best = (float(margin[k]), k, name)
    assert best is not None  # a plan has at least one drone
    value, k, drone = best
    return DistanceCheck(
        "workspace", value >= 0.0, value, 0.0, float(fine.t[k]), (drone,), "workspace"
    )


# --------------------------------------------------------------------------- mesh clearance
def _structure(plan: Plan, fine: FineSamples, mesh: trimesh.Trimesh) -> DistanceCheck:
    required = plan.scene.mission.safety.obstacle_margin_m
    names = list(fine.drones)
    points = np.concatenate([fine.drones[n].p for n in names])
    n = len(fine.t)
    # The geometry package loads trimesh: imported only when a mesh is checked.

    # The geometry package loads trimesh: imported only when a mesh is checked.
    from stlmission.geometry.clearance import mesh_clearance

    value, index, _ = mesh_clearance(mesh, points, n)
    drone, k = names[index // n], index % n
    return DistanceCheck(
        "structure",
        _within(required, value),
        value,
        required,
        float(fine.t[k]),
        (drone,),
        "structure",
    )


def structure_mesh_of(plan: Plan, mesh_path: str | Path | None = None) -> trimesh.Trimesh:
    """The real structure mesh of the plan's scene (or the file ``mesh_path``, in metres).

    Raises
    ------
    GeometryError
        The mesh cannot be rebuilt or loaded.
    """
    import trimesh

    if mesh_path is not None:
        import io

        data = read_input_bytes(mesh_path)  # a regular file: a FIFO must not block
        kind = Path(mesh_path).suffix.lower().lstrip(".") or "stl"
        try:
            loaded = trimesh.load(io.BytesIO(data), file_type=kind, force="mesh")
        except Exception as exc:  # trimesh raises many kinds
            raise GeometryError(f"{mesh_path}: cannot load the mesh: {exc}") from None
        if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
            raise GeometryError(f"{mesh_path}: no triangles in the mesh")
        file_mesh: trimesh.Trimesh = loaded
        return file_mesh

    from stlmission.geometry import structure_mesh  # loads trimesh, as this path does

    mesh: trimesh.Trimesh = structure_mesh(plan.scene)
    return mesh


# --------------------------------------------------------------------------- durations
