"""Progress of long steps: log lines, and live status for a display that can show it.

A stage takes ``progress``, a callable that receives plain log lines (what ``-v`` prints,
and what a CI log keeps). A display that can also show a live status line (the command
line's, :mod:`stlmission.cli.progress`) has a ``status`` method as well; the stages send
it the step they are at through :func:`status` (the IPOPT iteration and robustness, the
simulated time, the drone being flown...), which does nothing for a plain callable. So a
library user's ``print`` keeps working, and no stage knows how the status is drawn.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

Progress = Callable[[str], None]


def status(progress: Any, task: str, text: str, fraction: float | None = None) -> None:
    """Show ``text`` as the live status of ``task`` (``fraction`` done, when known).

    ``progress`` is a stage's progress argument: ``None``, a plain callable (then
    nothing is shown), or a display with a ``status(task, text, fraction)`` method.
    """
    show = getattr(progress, "status", None)
    if callable(show):
        show(task, text, fraction)


def finished(progress: Any, task: str) -> None:
    """Remove the live status of ``task`` (a no-op for a plain callable)."""
    done = getattr(progress, "finished", None)
    if callable(done):
        done(task)
