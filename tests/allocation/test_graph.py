"""Routing geometry and flight-time estimates."""

from __future__ import annotations

import numpy as np
import pytest

from stlmission.allocation.graph import leg_times, plan_routes, segments_hit_boxes
from stlmission.kernel.errors import InfeasibleError
from stlmission.maths.dynamics import Limits, leg_time_s

LO = np.array([[-1.0, -1.0, 0.0]])
HI = np.array([[1.0, 1.0, 10.0]])
WS_LO = np.array([-20.0, -20.0, 0.0])
WS_HI = np.array([20.0, 20.0, 20.0])


def test_slab_test() -> None:
    a = np.array([[-5, 0, 5], [-5, 3, 5], [-5, 1, 5], [0, 0, 11], [-5, -5, 5]], dtype=float)
    b = np.array([[5, 0, 5], [5, 3, 5], [5, 1, 5], [0, 0, 12], [5, 5, 5]], dtype=float)
    hit = segments_hit_boxes(a, b, LO, HI)
    # through; beside; along a face (grazing is free); above; diagonal through the axis.
    assert hit.tolist() == [True, False, False, False, True]


def test_leg_times_match_dynamics() -> None:
    rng = np.random.default_rng(0)
    deltas = rng.normal(size=(50, 3)) * 20
    vmax, amax = np.array([8.0, 6.0, 3.0]), np.array([3.0, 2.0, 1.5])
    expected = [leg_time_s(np.zeros(3), d, Limits(tuple(vmax), tuple(amax))) for d in deltas]
    assert leg_times(deltas, vmax, amax) == pytest.approx(expected)


def test_route_goes_around_the_box() -> None:
    pts = np.array([[-5.0, 0.0, 5.0], [5.0, 0.0, 5.0], [-5.0, 5.0, 5.0]])
    routes = plan_routes(pts, LO, HI, WS_LO, WS_HI, margin_m=0.5)
    via = routes[0][1]
    assert len(via) >= 1
    poly = np.vstack([pts[0], via, pts[1]])
    assert not segments_hit_boxes(poly[:-1], poly[1:], LO, HI).any()
    assert np.allclose(routes[1][0], via[::-1])
    assert len(routes[0][2]) == 0  # a clear straight leg keeps no via-point
    length = np.linalg.norm(np.diff(poly, axis=0), axis=1).sum()
    assert length < 10 + 2 * 1.5  # around the 2 m wide box, not over its 10 m top


def test_point_inside_an_obstacle() -> None:
    pts = np.array([[0.0, 0.0, 5.0], [5.0, 0.0, 5.0]])
    with pytest.raises(InfeasibleError, match="inside obstacle"):
        plan_routes(pts, LO, HI, WS_LO, WS_HI, margin_m=0.5, names=["pylon target x", "b"])
