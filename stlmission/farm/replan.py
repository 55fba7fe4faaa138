"""Replanning the rest of a farm's day after a lost drone or a late sortie.

An event happens at a time of the day (``time: "HH:MM[:SS]"``):

* ``lost_drone: NAME``: the drone is gone. Its sortie in the air at that time is void
  (its tasks are flown again) and its later sorties are given to the other drones.
* ``late_sortie: NAME`` with ``delay_s``: the sortie, not yet started, cannot take off
  before the event time plus the delay (a crew or weather hold).

Every sortie that took off before the event is kept as it was (the lost drone's void
one aside). The sorties not yet flown are scheduled again by the rules of
:func:`stlmission.farm.sorties.schedule` on the remaining drones, none of them swapping
or taking off before the event. A sortie flown by the same drone as before keeps its
artefacts (its plan does not depend on when it flies); one given to another drone is
planned again. The farm's certificate is then made over the whole day.
"""

from __future__ import annotations

from dataclasses import dataclass

from stlmission.farm.sorties import Schedule, ScheduledSortie, TurbineSorties, reschedule
from stlmission.kernel.errors import EventError
from stlmission.model.farm import FarmEvent, FarmMission


@dataclass(frozen=True)
class RestOfDay:
    """The day after an event: the new schedule, the sorties kept as flown
    (``booked``), the lost drone's sortie in the air (``void``) and the sorties
    scheduled again (``rest``), none of which swaps or takes off before ``opens_s``."""

    schedule: Schedule
    booked: tuple[ScheduledSortie, ...]
    void: tuple[str, ...]
    rest: tuple[str, ...]
    opens_s: float

    def summary(self) -> str:
        return (
            f"{len(self.booked)} sorties kept, {len(self.void)} void, "
            f"{len(self.rest)} scheduled again: {self.schedule.summary()}"
        )


def rest_of_day(
    farm: FarmMission,
    per_turbine: tuple[TurbineSorties, ...],
    old: tuple[ScheduledSortie, ...],
    event: FarmEvent,
) -> RestOfDay:
    """Schedule what is left of the day ``old`` after ``event`` (module docstring).

    Raises
    ------
    EventError
        The late sortie had already taken off at the event.
    InfeasibleError
        No drone left for a sortie, or the rest of the day no longer fits the window.
    """
    t = event.time_s
    lost = frozenset({event.lost_drone} if event.lost_drone is not None else ())
    booked = tuple(s for s in old if s.start_s < t and not (s.drone in lost and s.end_s > t))
    void = tuple(s.name for s in old if s.drone in lost and s.start_s < t < s.end_s)
    kept = {s.name for s in booked}
    rest = tuple(
        s.name for s in sorted(old, key=lambda s: (s.start_s, s.name)) if s.name not in kept
    )
    if event.late_sortie is not None and event.late_sortie in kept:
        raise EventError(f"sortie {event.late_sortie} took off before {event.summary()}")
    late = {event.late_sortie: t + event.delay_s} if event.late_sortie is not None else {}
    day = reschedule(farm, per_turbine, booked, rest, opens_s=t, lost=lost, not_before=late)
    return RestOfDay(day, booked, void, rest, t)
