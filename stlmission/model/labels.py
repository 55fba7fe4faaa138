"""Labels shared by the spec and the plan: task windows and clause kinds and labels."""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum

from stlmission.kernel.artefacts.codec import JsonCodec


@dataclass(frozen=True)
class TaskWindow(JsonCodec):
    """When and by whom a task is done, as planned (``reversed``: scan end → start)."""

    task: str
    kind: str
    drone: str
    start_s: float
    end_s: float
    reversed: bool = False


class ClauseKind(StrEnum):
    """What a top-level clause is about; equal to its value (``ClauseKind.HOME == "home"``),
    which plan.json and report.json store."""

    WORKSPACE = "workspace"
    OBSTACLES = "obstacles"
    SEPARATION = "separation"
    PYLON = "pylon"
    SCAN = "scan"
    HOME = "home"
    ENDURANCE = "endurance"
    EXTRA = "extra"
    POINTING = "pointing"

    @property
    def is_task(self) -> bool:
        """A task clause (pylon visit or blade scan), which the allocation fixes."""
        return self in (ClauseKind.PYLON, ClauseKind.SCAN)

    @property
    def is_safety(self) -> bool:
        """A clause that must hold over the whole horizon (workspace, obstacles, separation)."""
        return self in (ClauseKind.WORKSPACE, ClauseKind.OBSTACLES, ClauseKind.SEPARATION)


@dataclass(frozen=True)
class ClauseLabel(JsonCodec):
    """A clause's name, kind and drone as stored in plan.json (``clauses``), in the order
    of the formula's top-level operands; ``from_s`` as in :class:`Clause`."""

    name: str
    kind: ClauseKind
    drone: str | None
    from_s: float | None = None
