"""The farm's clauses: separation between sorties sharing airspace (against analytic
distances), drones on their pads, and the separation repair."""

from __future__ import annotations

import dataclasses
from pathlib import Path
from types import SimpleNamespace
from typing import Any

import numpy as np
import pytest

from stlmission.farm.certificate import RATE_HZ, farm_clauses, separate, track_of
from stlmission.farm.sorties import ScheduledSortie, TurbineSorties, schedule
from stlmission.model.farm_parsing import load_farm

TINY = Path(__file__).with_name("tiny_farm.yaml")
SPEED = (6.0, 6.0, 3.0)


class Line:
    """A straight flight ``p(t) = a + (b - a) t / T`` (a stand-in for a sortie plan)."""

    def __init__(self, a: Any, b: Any, duration: float) -> None:
        self.a, self.b, self.duration = np.asarray(a, float), np.asarray(b, float), duration

    def evaluate(self, t: np.ndarray) -> Any:
        u = np.clip(np.asarray(t) / self.duration, 0.0, 1.0)[:, None]
        return SimpleNamespace(p=self.a + (self.b - self.a) * u)


def _plan(a: Any, b: Any, duration: float) -> Any:
    limits = SimpleNamespace(max_velocity_mps=SPEED)
    return SimpleNamespace(drones=[SimpleNamespace(waypoints=Line(a, b, duration), limits=limits)])


def _sortie(name: str, drone: str, turbine: str, start: float, duration: float) -> ScheduledSortie:
    return ScheduledSortie(
        name, drone, turbine, "van", ("pylon_1",), start, duration, duration, None
    )


def test_crossing_sorties_separation_against_the_analytic_distance() -> None:
    farm = load_farm(TINY)
    a = _sortie("ta_s1", "d1", "ta", 32400.0, 40.0)
    b = _sortie("tb_s1", "d2", "tb", 32400.0, 40.0)
    # Two flights crossing at right angles, 2 m apart in height, both at the crossing at
    # t = 20 s: their least distance is 2 m, at that instant.
    pa = _plan((60.0, 0.0, 20.0), (140.0, 0.0, 20.0), 40.0)
    pb = _plan((100.0, -40.0, 22.0), (100.0, 40.0, 22.0), 40.0)
    tracks = [track_of(a, pa), track_of(b, pb)]
    clauses = farm_clauses(farm, tracks, {"ta_s1": ("tb",), "tb_s1": ("ta",)}, {})
    sep = next(c for c in clauses if c.kind == "separation")
    gamma = farm.safety.separation_m
    bound = 1.5 * np.linalg.norm(SPEED) * 2 / RATE_HZ
    assert sep.sampled
    assert 2.0 - gamma - bound <= sep.margin <= 2.0 - gamma
    assert not sep.holds


def test_sorties_in_separate_airspace_need_no_sampling() -> None:
    farm = load_farm(TINY)
    a = _sortie("ta_s1", "d1", "ta", 32400.0, 40.0)
    b = _sortie("tb_s1", "d2", "tb", 32410.0, 40.0)
    pa = _plan((0.0, -20.0, 10.0), (0.0, -30.0, 10.0), 40.0)
    pb = _plan((200.0, -20.0, 10.0), (200.0, -30.0, 10.0), 40.0)
    clauses = farm_clauses(
        farm, [track_of(a, pa), track_of(b, pb)], {"ta_s1": ("tb",), "tb_s1": ("ta",)}, {}
    )
    sep = next(c for c in clauses if c.kind == "separation")
    assert not sep.sampled and sep.holds
    assert sep.margin == pytest.approx(200.0 - farm.safety.separation_m)


def test_a_sortie_over_a_parked_drone_breaks_the_parked_clause() -> None:
    farm = load_farm(TINY)
    pad = farm.pad_of(farm.fleet[1])
    a = _sortie("ta_s1", "d1", "ta", 32400.0, 40.0)
    over = (pad[0], pad[1], pad[2] + 1.0)
    clauses = farm_clauses(
        farm, [track_of(a, _plan(over, (0.0, -20.0, 10.0), 40.0))], {"ta_s1": ("tb",)}, {}
    )
    parked = next(c for c in clauses if c.kind == "parked")
    assert parked.name == "parked(ta_s1, d2)"
    assert parked.margin <= 1.0 - farm.safety.separation_m
    assert not parked.holds


def test_the_repair_separates_sorties_that_share_airspace() -> None:
    farm = load_farm(TINY)
    per = tuple(
        TurbineSorties(
            name,
            "van",
            ("d1", "d2"),
            (("pylon_1",),),
            ((40.0, 40.0),),
            ((38.0, 38.0),),
            30.0,
            1,
            10.0,
        )
        for name in ("ta", "tb")
    )
    day = schedule(farm, per)
    assert day.sorties[0].start_s == day.sorties[1].start_s  # both leave at once
    plans = {
        "ta_s1": _plan((60.0, 0.0, 20.0), (140.0, 0.0, 20.0), 40.0),
        "tb_s1": _plan((100.0, -40.0, 20.0), (100.0, 40.0, 20.0), 40.0),
    }
    near = {"ta_s1": ("tb",), "tb_s1": ("ta",)}
    fixed, clauses, repairs = separate(farm, per, day, plans, near, {})
    assert len(repairs) == 1
    first, second = sorted(fixed.sorties, key=lambda s: s.start_s)
    assert second.start_s >= first.end_s
    assert [s.drone for s in sorted(fixed.sorties, key=lambda s: s.name)] == [
        s.drone for s in sorted(day.sorties, key=lambda s: s.name)
    ]
    assert all(c.holds for c in clauses if c.kind == "separation")
    assert dataclasses.replace(fixed, order=day.order).makespan_s > day.makespan_s
