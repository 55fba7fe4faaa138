r"""Endurance: how long a drone may be away from its home region, as an STL clause and as
an independent measurement of a trajectory.

A drone with ``endurance_s`` :math:`E_d` takes off from its home box
:math:`\mathrm{hm}_d` at the mission start :math:`t_s` (every schedule starts there) and
must be back in it *for good* by :math:`t_s + E_d`. As STL, evaluated at the spec's
start :math:`t_0` (:math:`t_0 = t_s` for a plan, later in a replan):

.. math::

    \mathrm{end}_d = \square_{[\max(0,\, t_s + E_d - t_0),\; T_N - t_0]}
        \mathrm{in\_box}(d, \mathrm{hm}_d).

Its robustness is a distance in metres like every other clause's: the least depth of
the drone inside its home box from :math:`t_s + E_d` on. With robustness ζ the drone is
ζ inside the box from then on; negative, it is still (or again) that far outside.

Why this form. The airborne time, from leaving the box to being back in it for good, is
at most :math:`(t_s + E_d) - t_s = E_d` whenever the clause holds, because a drone
cannot leave before the mission starts: the clause implies the limit, as every fixed
clause implies what it fixes. It is exact for a drone that takes off at the start (what
the allocator plans) and stricter for one that waits at home first. The exact statement
"for every t, out of the box at t implies home on :math:`[t + E_d, T_N]`" needs a
window that ends at :math:`T_N` from a moving :math:`t`, which a bounded STL formula
cannot state; a disjunction over take-off samples can, at one operand per sample. A
time margin turned into metres (``speed × (E_d − airborne)``) would need a speed scale
with no physical meaning here and is not a predicate the optimiser can hold; the home
box depth is what ``home`` clauses already measure.

The clause is a pure function of (drone, home box, endurance, start, horizon):
:func:`endurance_formula`. :func:`airborne` measures the same thing on any sampled
trajectory without STL (the independent check of ``report``, ``validate`` and
``simulate``; :func:`fleet_airborne` for every drone of a mission).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from stlmission.kernel._types import FloatArray
from stlmission.kernel.artefacts.codec import JsonCodec
from stlmission.maths.stl import Always, Formula, InBox, Interval
from stlmission.model.mission import Mission

#: Slack of the independent measurement's limit check (seconds): the certificate is on
#: the sample grid, the measurement on a finer one.
AIRBORNE_ATOL_S = 1e-6


def endurance_formula(
    drone: str,
    home_box: str,
    endurance_s: float,
    *,
    horizon_s: float,
    takeoff_s: float = 0.0,
    start_time_s: float = 0.0,
) -> Formula:
    r"""The endurance clause of ``drone`` (module docstring), relative to ``start_time_s``.

    Parameters
    ----------
    drone, home_box
        The drone and the name of its home box in the spec's environment.
    endurance_s
        :math:`E_d`, seconds airborne at most.
    horizon_s
        :math:`T_N` (mission time).
    takeoff_s
        :math:`t_s`, the mission time at which the drone may leave home (the mission
        start).
    start_time_s
        :math:`t_0`, the mission time at which the formula is evaluated.
    """
    if not endurance_s > 0:
        raise ValueError("Expected endurance_s > 0.")
    span = horizon_s - start_time_s
    if not span >= 0:
        raise ValueError("Expected horizon_s >= start_time_s.")
    lo = min(max(0.0, takeoff_s + endurance_s - start_time_s), span)
    return Always(Interval(lo, span), InBox(drone, home_box))


@dataclass(frozen=True)
class Airborne(JsonCodec):
    """A drone's time away from home on a sampled trajectory.

    ``left_s`` is the first sample outside the home box (``None``: never left);
    ``home_s`` the first sample from which it stays inside to the end (``None``: not
    home at the end); ``airborne_s`` = ``home_s − left_s`` (0 if it never left,
    ``None`` if it is not home at the end); ``deadline_s`` = take-off + endurance, the
    time by which it must be home for good; ``overrun_s`` how far past the deadline it
    gets home (``None`` if never; negative: time to spare).
    """

    drone: str
    endurance_s: float
    deadline_s: float
    left_s: float | None
    home_s: float | None
    airborne_s: float | None
    overrun_s: float | None

    #: Written beside the fields (report.json ``checks.endurance``), ignored on reading.
    __json_derived__ = ("passed",)

    def __post_init__(self) -> None:
        if not self.endurance_s > 0:
            raise ValueError("Expected endurance_s > 0.")

    @property
    def passed(self) -> bool:
        """Home for good by the deadline."""
        return self.overrun_s is not None and self.overrun_s <= AIRBORNE_ATOL_S

    def text(self) -> str:
        """'e1 airborne 178.5 s (left home at 0.3 s, back for good at 178.8 s), 28.8 s
        beyond its endurance_s = 150 s' (or '... within ...')."""
        if self.home_s is None:
            return (
                f"{self.drone} is not back home for good by the end of the plan "
                f"(endurance_s = {self.endurance_s:g} s, due home by {self.deadline_s:g} s)"
            )
        if self.left_s is None:
            return f"{self.drone} never leaves home (endurance_s = {self.endurance_s:g} s)"
        assert self.overrun_s is not None and self.airborne_s is not None
        where = "beyond" if self.overrun_s > AIRBORNE_ATOL_S else "within"
        amount = abs(self.overrun_s)
        return (
            f"{self.drone} airborne {self.airborne_s:.1f} s (left home at {self.left_s:.1f} s, "
            f"back for good at {self.home_s:.1f} s), {amount:.1f} s {where} its "
            f"endurance_s = {self.endurance_s:g} s"
        )


def airborne(
    drone: str,
    times: FloatArray,
    positions: FloatArray,
    home_lo: tuple[float, float, float],
    home_hi: tuple[float, float, float],
    endurance_s: float,
    takeoff_s: float = 0.0,
) -> Airborne:
    """Measure ``drone``'s time away from the box ``[home_lo, home_hi]`` on samples
    ``positions`` (n, 3) at ``times`` (n,), against ``endurance_s`` from ``takeoff_s``.

    Plain box membership on the given samples, no STL: an independent check of
    :func:`endurance_formula` on a denser grid than the certificate's.
    """
    t = np.asarray(times, dtype=float)
    p = np.asarray(positions, dtype=float)
    if t.ndim != 1 or p.shape != (len(t), 3) or len(t) == 0:
        raise ValueError("Expected times (n,) and positions (n, 3) with n >= 1.")
    inside = np.all((p >= np.asarray(home_lo)) & (p <= np.asarray(home_hi)), axis=1)
    outside = np.flatnonzero(~inside)
    deadline = takeoff_s + endurance_s
    if len(outside) == 0:
        first = float(t[0])
        return Airborne(drone, endurance_s, deadline, None, first, 0.0, first - deadline)
    left = float(t[outside[0]])
    if not inside[-1]:
        return Airborne(drone, endurance_s, deadline, left, None, None, None)
    home = float(t[outside[-1] + 1])
    return Airborne(drone, endurance_s, deadline, left, home, home - left, home - deadline)


def fleet_airborne(
    mission: Mission, times: FloatArray, positions: Mapping[str, FloatArray]
) -> tuple[Airborne, ...]:
    """:func:`airborne` of each drone of ``positions`` (name → (n, 3) samples at
    ``times``) that has an ``endurance_s``, from its home box ``home_m`` ±
    ``home_half_size_m``, take-off at the mission start."""
    half = mission.home_half_size_m
    out = []
    for name, p in positions.items():
        drone = mission.drone(name)
        if drone.endurance_s is None:
            continue
        home = np.asarray(drone.home_m, dtype=float)
        lo, hi = home - half, home + half
        out.append(airborne(name, times, p, _vec(lo), _vec(hi), drone.endurance_s))
    return tuple(out)


def _vec(values: FloatArray) -> tuple[float, float, float]:
    x, y, z = (float(v) for v in values)
    return (x, y, z)
