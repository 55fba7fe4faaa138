"""The refiner's scan encoding and the exact evaluator agree (issue #18).

The NLP unfolds the specification's own scan predicates (``tube``, ``speed(d, τ)``, the
span-coordinate ends); evaluated at the refined plan, every row the NLP builds for them
must equal the exact robustness of the same predicate at the same sample.
"""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.allocation import allocate
from stlmission.geometry import extract_scene
from stlmission.maths.stl import Speed, Tube, robustness_signal
from stlmission.maths.stl.smooth import path_offset_expr
from stlmission.refinement import RefineSettings, _FixedNLP, problem_from_allocation, refine
from stlmission.spec import build_spec, plan_trace, scan_body, scan_ends
from tests.geometry.support import mission

ca = pytest.importorskip("casadi")


@pytest.fixture(scope="module")
def mockup():  # type: ignore[no-untyped-def]
    m = mission("mockup_2uav")
    problem = problem_from_allocation(allocate(extract_scene(m)))
    return problem, refine(problem)


def test_nlp_rows_equal_the_exact_scan_predicates(mockup) -> None:  # type: ignore[no-untyped-def]
    problem, plan = mockup
    assert plan.passed, plan.reason
    settings = RefineSettings.from_mission(plan.scene.mission, max_iterations=10)
    nlp = _FixedNLP(problem, settings, None)
    nlp.set_initial({d.name: d.waypoints for d in plan.drones}, plan.robustness)
    x = nlp.model.x

    def value(expr):  # type: ignore[no-untyped-def]
        return np.asarray(ca.Function("f", [x], [expr])(nlp.x0), dtype=float).ravel()

    spec = build_spec(plan.scene)
    trace = plan_trace(plan)
    env = spec.environment
    scans = {s.name: s for s in plan.scene.scans}
    checked = {"tube": 0, "speed": 0, "ends": 0}
    for w in plan.windows:
        if w.task not in scans:
            continue
        scan = scans[w.task]
        end = w.start_s + scan.dwell_s
        tol = 1e-9 * max(1.0, abs(end))
        idx = np.flatnonzero((nlp.times >= w.start_s - tol) & (nlp.times <= end + tol))
        tube, speed = scan_body(scan, w.drone, nlp.T).operands  # type: ignore[attr-defined]
        assert isinstance(tube, Tube) and isinstance(speed, Speed)
        exact_tube = robustness_signal(tube, trace, env)[idx]
        rows = nlp.S[w.drone][idx.tolist(), :]
        offset = value(path_offset_expr(rows, env.path(tube.path))).reshape(-1, 3)
        nlp_tube = tube.radius - np.linalg.norm(offset, axis=1)
        np.testing.assert_allclose(nlp_tube, exact_tube, rtol=0, atol=1e-9)
        nlp_speed = value(nlp._signals[speed])[idx]
        exact_speed = robustness_signal(speed, trace, env)[idx]
        np.testing.assert_allclose(nlp_speed, exact_speed, rtol=0, atol=1e-9)
        for cond, i in zip(scan_ends(scan, w.drone, w.reversed), (idx[0], idx[-1])):
            nlp_end = value(nlp._signals[cond])[i]
            exact_end = robustness_signal(cond, trace, env)[i]
            assert abs(nlp_end - exact_end) <= 1e-9
            assert exact_end >= plan.smooth_robustness - 1e-6
        checked["tube"] += idx.size
        checked["speed"] += idx.size
        checked["ends"] += 2
    assert checked["tube"] > 0 and checked["ends"] == 2 * len(scans)


def test_sweeps_cover_the_span_window_exactly(mockup) -> None:  # type: ignore[no-untyped-def]
    """Span coordinate at the first and last sample of every sweep, measured directly."""
    _, plan = mockup
    trace = plan_trace(plan)
    scans = {s.name: s for s in plan.scene.scans}
    for w in plan.windows:
        if w.task not in scans:
            continue
        scan = scans[w.task]
        k0 = round((w.start_s - trace.t0) / trace.dt)
        k1 = round((w.start_s + scan.dwell_s - trace.t0) / trace.dt)
        u, o = np.array(scan.span_direction), np.array(scan.span_origin_m)
        sigma = (trace.position(w.drone)[[k0, k1]] - o) @ u
        s0, s1 = scan.span_window()
        first, last = (sigma[1], sigma[0]) if w.reversed else (sigma[0], sigma[1])
        assert first <= s0 - plan.smooth_robustness + 1e-6
        assert last >= s1 + plan.smooth_robustness - 1e-6
