"""The independent checks on the fine (100 Hz) re-sampling of a plan: limits, dynamics
residual, separation, obstacle boxes, workspace and structure clearance.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from stlmission._types import FloatArray
from stlmission.dynamics import VELOCITY_GAIN, FineSamples
from stlmission.report.results import DistanceCheck, DynamicsCheck, _vec

if TYPE_CHECKING:
    import trimesh

    from stlmission.plan import Plan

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


def _obstacles(plan: Plan, fine: FineSamples) -> DistanceCheck:
    best: tuple[float, int, str, str] | None = None
    for name, s in fine.drones.items():
        for o in plan.scene.obstacles:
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
    from stlmission.geometry.clearance import mesh_clearance

    names = list(fine.drones)
    points = np.concatenate([fine.drones[n].p for n in names])
    n = len(fine.t)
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

    from stlmission.errors import GeometryError

    if mesh_path is not None:
        import io

        from stlmission._files import read_input_bytes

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
    from stlmission.geometry import structure_mesh

    mesh: trimesh.Trimesh = structure_mesh(plan.scene)
    return mesh


# --------------------------------------------------------------------------- durations
