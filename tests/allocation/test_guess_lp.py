"""The initial-guess LP passed to HiGHS directly equals the cvxpy model it replaces.

The LP is degenerate, so only the very same model guarantees the same vertex: the tests
compare the model (bit for bit) and the solution (bit for bit) with cvxpy's on the
mock-up's LPs and on random ones at several segment times.
"""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from stlmission.allocation.guess import TIGHTEN, GuessInfeasible, bounded_trajectory
from stlmission.allocation.guess_lp import build_guess_lp, solve_guess_lp
from stlmission.maths.dynamics import ACCEL_DELTA_FACTOR, VELOCITY_GAIN, delta_rows
from stlmission.model.mission import Drone


def _cvxpy_lp(segment_time_s, dmax, bounds):  # type: ignore[no-untyped-def]
    """The LP as it was written in cvxpy (stlmission 0.x): its HiGHS data and positions."""
    cp = pytest.importorskip("cvxpy")
    T = segment_time_s
    P_lo, P_hi, V_lo, V_hi = bounds
    n = P_lo.shape[0]
    p = cp.Variable((n, 3))
    v = cp.Variable((n, 3))
    dp, dv = delta_rows(n - 1, T)
    delta = dp @ p + dv @ v
    cons = [
        v[1:] == v[:-1] + (VELOCITY_GAIN / T) * delta,
        cp.abs(delta) <= np.tile(dmax, (n - 1, 1)),
        p >= P_lo,
        p <= P_hi,
        v >= V_lo,
        v <= V_hi,
    ]
    prob = cp.Problem(cp.Minimize(cp.sum(cp.abs(delta)) + 1e-3 * T * cp.sum(cp.abs(v))), cons)
    data, _, _ = prob.get_problem_data(cp.HIGHS)
    prob.solve(solver=cp.HIGHS)
    return data, prob.status, None if p.value is None else np.asarray(p.value)


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=float).view(np.uint64)


def _assert_same_as_cvxpy(segment_time_s, dmax, bounds) -> None:  # type: ignore[no-untyped-def]
    data, status, positions = _cvxpy_lp(segment_time_s, dmax, bounds)
    lp = build_guess_lp(segment_time_s, dmax, bounds)
    A = data["A"].tocsc()
    A.sort_indices()
    eq = 3 * (lp.n - 1)
    assert lp.shape == A.shape
    np.testing.assert_array_equal(lp.start, A.indptr)
    np.testing.assert_array_equal(lp.index, A.indices)
    np.testing.assert_array_equal(_bits(lp.value), _bits(A.data))
    np.testing.assert_array_equal(_bits(lp.c), _bits(data["c"]))
    np.testing.assert_array_equal(_bits(lp.row_hi), _bits(data["b"]))
    np.testing.assert_array_equal(lp.row_lo[:eq], data["b"][:eq])
    assert np.isneginf(lp.row_lo[eq:]).all()
    mine_status, mine = solve_guess_lp(lp)
    assert mine_status == status
    if positions is None:
        assert mine is None
    else:
        assert mine is not None
        np.testing.assert_array_equal(_bits(mine), _bits(positions))


def _random_bounds(rng: np.random.Generator, n: int):  # type: ignore[no-untyped-def]
    lo = -rng.uniform(1.0, 5.0, (n, 3))
    hi = rng.uniform(1.0, 5.0, (n, 3))
    lo[0] = hi[0] = 0.3
    vlo, vhi = np.full((n, 3), -2.0), np.full((n, 3), 2.0)
    vlo[0] = vhi[0] = vlo[-3:] = vhi[-3:] = 0.0  # zero bounds: +0.0 as cvxpy writes them
    return lo, hi, vlo, vhi


@pytest.mark.parametrize("segment_time_s", [1.0, 0.7, 1 / 3, 0.25, 2.0])
def test_random_lp_equals_cvxpy_model_and_vertex(segment_time_s: float) -> None:
    rng = np.random.default_rng(7)
    bounds = _random_bounds(rng, 15)
    dmax = np.array([0.3, 0.2, 0.4]) * segment_time_s**2
    _assert_same_as_cvxpy(segment_time_s, dmax, bounds)


def test_infeasible_lp_has_the_cvxpy_status_and_raises() -> None:
    rng = np.random.default_rng(3)
    P_lo, P_hi, V_lo, V_hi = _random_bounds(rng, 8)
    P_lo[-1], P_hi[-1] = 40.0, 41.0  # unreachable at the acceleration bound
    bounds = (P_lo, P_hi, V_lo, V_hi)
    dmax = np.array([0.1, 0.1, 0.1])
    _assert_same_as_cvxpy(1.0, dmax, bounds)
    status, positions = solve_guess_lp(build_guess_lp(1.0, dmax, bounds))
    assert (status, positions) == ("infeasible", None)

    drone = Drone("uav1", (0.0, 0.0, 0.0), (2.0, 2.0, 2.0), (0.2, 0.2, 0.2))
    with pytest.raises(GuessInfeasible, match="LP of uav1 is infeasible"):
        bounded_trajectory(drone, 1.0, 0.0, bounds, np.zeros(3))


def test_mockup_guess_lps_equal_cvxpy(mockup_mission) -> None:  # type: ignore[no-untyped-def]
    from stlmission.allocation import allocate
    from stlmission.allocation.guess import guess_bounds
    from stlmission.geometry import extract_scene
    from stlmission.model.mission_parsing import load_mission

    scene = extract_scene(load_mission(mockup_mission))
    alloc = allocate(scene)
    grid = scene.mission.solver.grid
    for drone, route, guess in zip(scene.mission.fleet, alloc.routes, alloc.initial_guess):
        bounds = guess_bounds(scene, drone, route, grid)
        T = grid.segment_time_s
        dmax = ACCEL_DELTA_FACTOR * np.asarray(drone.max_acceleration_mps2) * T**2 * (1 - TIGHTEN)
        _assert_same_as_cvxpy(T, dmax, bounds)
        expected = bounded_trajectory(drone, T, 0.0, bounds, np.zeros(3))
        np.testing.assert_array_equal(guess.waypoints.positions, expected.positions)


def test_allocation_does_not_import_cvxpy(mockup_mission) -> None:  # type: ignore[no-untyped-def]
    code = (
        "import sys\n"
        "from stlmission.model.mission_parsing import load_mission\n"
        "from stlmission.application.stages import allocate_stage, targets_stage\n"
        f"scene, doc = targets_stage(load_mission({str(mockup_mission)!r}))\n"
        "allocate_stage(scene, doc)\n"
        "print(sorted(m for m in sys.modules if m.split('.')[0] in ('cvxpy', 'scipy')"
        " and m.startswith(('cvxpy', 'scipy.stats'))))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
