r"""Planning the heading: one small linear programme per drone after the positions.

The yaw does not enter any position constraint (workspace, obstacles, separation, tubes,
speeds), so it is planned *after* the position refinement, drone by drone, and the whole
formula — the pointing clauses included — is then certified on the result. This keeps
the position NLP as it was (no trigonometry, no extra coupling) and costs one LP per
drone (HiGHS through scipy).

Per drone, over its waypoints :math:`(\psi_k, \omega_k)` (:mod:`stlmission.camera.heading`):

.. math::

    \min_{\psi, \omega, s, e, u} \; s + \tfrac{1}{10\,n}\sum_i e_i + \mu \sum_k u_k
    \quad\text{s.t.}\quad
    \omega_{k+1} = \omega_k + \tfrac{15}{8}\Delta_k/T,\;
    |\omega_k| \le \omega_{max},\; |\Delta_k| \le u_k \le \alpha_{max}T^2\sqrt3/5,

    |d_i(\psi(t_i) - \psi^*_i)| \le e_i \le s \;\; \text{at every task sample } t_i,
    \qquad \psi_0 = 0,\; \omega_0 = \omega_N = 0,

where :math:`\psi^*_i = \operatorname{atan2}(w_y, w_x)` points the axis at the aim point
(:func:`stlmission.model.aiming.aim_paths`), unwrapped along each window and shifted by whole
turns to the one nearest the previous window's, and :math:`d_i = \lVert w_{xy}\rVert` turns
a yaw error into metres (the miss distance is :math:`d_i|\delta\psi|` to first order).
The task samples are the plan's grid at twice its rate inside the drone's windows. The
LP only chooses the heading; the pointing clauses are evaluated exactly afterwards
(:func:`stlmission.maths.stl.exact.aim_miss`). Each drone starts facing +x (yaw 0) at rest.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np

from stlmission.camera.heading import Heading
from stlmission.kernel._types import FloatArray
from stlmission.kernel.errors import SpecError
from stlmission.maths.dynamics import (
    ACCEL_DELTA_FACTOR,
    VELOCITY_GAIN,
    Grid,
    Waypoints,
    shape_coefficients,
)
from stlmission.model.aiming import aim_path_name, aim_paths, aim_vectors, drone_windows
from stlmission.model.scene import Scene

#: Weight of the heading effort Σ|Δ_k| (rad) against the worst miss distance (m).
EFFORT_WEIGHT = 1e-4
#: Task samples per plan sample (the LP's grid inside windows).
DENSITY = 2


def target_yaw(
    scene: Scene, windows: Iterable[Any], drone: str, waypoints: Waypoints, grid: Grid
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """The task samples of ``drone``: their times, target yaws ψ* (unwrapped as in the
    module docstring) and weights d (m/rad)."""
    paths = aim_paths(scene)
    dwell = {task.name: task.dwell_s for task in scene.pylons}
    dwell.update({task.name: task.dwell_s for task in scene.scans})
    fine = Grid(grid.segment_time_s, grid.per_segment * DENSITY)
    times = fine.times(waypoints.start_time_s, waypoints.segments)
    out_t, out_psi, out_d = [], [], []
    previous = 0.0
    for w in drone_windows(windows, drone):
        inside = (times >= w.start_s - 1e-9) & (times <= w.start_s + dwell[w.task] + 1e-9)
        if not inside.any():
            continue
        t = times[inside]
        vec = aim_vectors(waypoints.evaluate(t).p, paths[aim_path_name(w.task)])
        psi = np.unwrap(np.arctan2(vec[:, 1], vec[:, 0]))
        psi += 2 * np.pi * np.round((previous - psi[0]) / (2 * np.pi))
        previous = float(psi[-1])
        out_t.append(t)
        out_psi.append(psi)
        out_d.append(np.hypot(vec[:, 0], vec[:, 1]))
    if not out_t:
        return np.zeros(0), np.zeros(0), np.zeros(0)
    return np.concatenate(out_t), np.concatenate(out_psi), np.concatenate(out_d)


def _sample_rows(times: FloatArray, start: float, T: float, segments: int) -> Any:
    """Sparse rows giving ψ(t) from [ψ_0..ψ_N, ω_0..ω_N] at absolute ``times``."""
    import scipy.sparse as sp

    rel = (np.asarray(times) - start) / T
    k = np.clip(np.floor(rel + 1e-12).astype(int), 0, segments - 1)
    tau = rel - k
    s, _, _ = shape_coefficients(tau)
    n = segments + 1
    rows = np.arange(times.size)
    # ψ(t) = ψ_k (1 − s) + ψ_{k+1} s + ω_k T (τ − s)
    data = np.concatenate([1 - s, s, T * (tau - s)])
    cols = np.concatenate([k, k + 1, n + k])
    return sp.csr_matrix((data, (np.tile(rows, 3), cols)), shape=(times.size, 2 * n))


def plan_heading(
    scene: Scene, windows: Iterable[Any], drone: str, waypoints: Waypoints, grid: Grid
) -> Heading:
    """The heading LP of the module docstring for one drone.

    Raises
    ------
    SpecError
        The drone has no camera, or the LP fails (it is always feasible: yaw 0 held).
    """
    import scipy.sparse as sp
    from scipy.optimize import linprog

    camera = scene.mission.camera_of(drone)
    if camera is None:
        raise SpecError(f"drone {drone} has no camera")
    T, N = waypoints.segment_time_s, waypoints.segments
    n = N + 1
    t, psi_star, d = target_yaw(scene, windows, drone, waypoints, grid)
    m = t.size
    # Variables: ψ (n), ω (n), u (N), e (m), s (1).
    n_var = 2 * n + N + m + 1
    iu, ie, i_s = 2 * n, 2 * n + N, 2 * n + N + m
    k = np.arange(N)
    # Δ_k = ψ_{k+1} − ψ_k − T ω_k as rows over (ψ, ω).
    delta = sp.csr_matrix(
        (
            np.concatenate([np.ones(N), -np.ones(N), -T * np.ones(N)]),
            (np.tile(k, 3), np.concatenate([k + 1, k, n + k])),
        ),
        shape=(N, n_var),
    )
    omega_step = sp.csr_matrix(
        (
            np.concatenate([np.ones(N), -np.ones(N)]),
            (np.tile(k, 2), np.concatenate([n + k + 1, n + k])),
        ),
        shape=(N, n_var),
    )
    a_eq = omega_step - (VELOCITY_GAIN / T) * delta
    u_rows = sp.csr_matrix((np.ones(N), (k, iu + k)), shape=(N, n_var))
    blocks = [delta - u_rows, -delta - u_rows]
    b_ub = [np.zeros(N), np.zeros(N)]
    if m:
        i = np.arange(m)
        A = _sample_rows(t, waypoints.start_time_s, T, N)
        A = sp.hstack([A, sp.csr_matrix((m, n_var - 2 * n))]).tocsr()
        weighted = sp.diags(d) @ A
        e_rows = sp.csr_matrix((np.ones(m), (i, ie + i)), shape=(m, n_var))
        s_rows = sp.csr_matrix((np.ones(m), (i, np.full(m, i_s))), shape=(m, n_var))
        blocks += [weighted - e_rows, -weighted - e_rows, e_rows - s_rows]
        b_ub += [d * psi_star, -d * psi_star, np.zeros(m)]
    c = np.zeros(n_var)
    c[iu : iu + N] = EFFORT_WEIGHT
    if m:
        c[ie : ie + m] = 0.1 / m
        c[i_s] = 1.0
    w_max = camera.max_yaw_rate_radps
    a_bound = camera.max_yaw_acceleration_radps2 * ACCEL_DELTA_FACTOR * T**2
    bounds = (
        [(0.0, 0.0)]
        + [(None, None)] * N  # ψ_0 = 0
        + [(0.0, 0.0)]
        + [(-w_max, w_max)] * (N - 1)
        + [(0.0, 0.0)]  # ω_0 = ω_N = 0
        + [(0.0, a_bound)] * N
        + [(0.0, None)] * (m + 1)
    )
    result = linprog(
        c,
        A_ub=sp.vstack(blocks).tocsr(),
        b_ub=np.concatenate(b_ub),
        A_eq=a_eq,
        b_eq=np.zeros(N),
        bounds=bounds,
        method="highs",
    )
    if result.status != 0:
        raise SpecError(f"the heading LP of drone {drone} failed: {result.message}")
    x = result.x
    return Heading(T, waypoints.start_time_s, x[:n], x[n : 2 * n])


def plan_headings(
    scene: Scene, windows: Iterable[Any], trajectories: Mapping[str, Waypoints], grid: Grid
) -> dict[str, Heading]:
    """Every drone's heading (:func:`plan_heading`)."""
    windows = tuple(windows)
    return {name: plan_heading(scene, windows, name, w, grid) for name, w in trajectories.items()}
