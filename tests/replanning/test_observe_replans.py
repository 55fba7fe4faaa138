"""The replan observer a benchmark replays a simulation's replan from."""

from __future__ import annotations

from typing import Any

import pytest

from stlmission.model.events import DelayedDrone, Event
from stlmission.replanning import policy
from tests.replanning.support import done_by, states_at


class _Stop(Exception):
    pass


def test_an_observer_sees_each_replan_as_it_starts_and_can_stop_it(mock_plan: Any) -> None:
    _, plan, _ = mock_plan
    event = Event(10.0, states_at(plan, 10.0), done_by(plan, 10.0), (DelayedDrone("uav1", 5.0),))
    seen: list[tuple[Any, ...]] = []

    def stop(*args: Any) -> None:
        seen.append(args)
        raise _Stop

    with pytest.raises(_Stop), policy.observe_replans(stop):
        policy.assured_replan(plan, event, None, begun=["pylon_1"])
    assert seen == [(event, None, ("pylon_1",))]
    assert not policy._observers  # removed on the way out, even after the raise
