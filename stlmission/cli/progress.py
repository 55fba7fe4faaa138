"""The command line's progress display: log lines plus a live status line on terminals.

On a terminal (and not ``-q``) the stages' status (:mod:`stlmission.kernel.progress`) is a rich
live line on stderr, with the elapsed time, cleared when the task ends; log lines print
above it. When stderr is not a terminal the status is not drawn, except under CI
(``CI`` set, as every CI system does), where it becomes a plain line every
:data:`CI_PERIOD_S` seconds per task, so a long job shows it is alive; a task that ends
within the first period prints nothing, so a short command's output (and its one-line
error) is the same under CI as anywhere else.
"""

from __future__ import annotations

import os
import sys
import time
from types import TracebackType
from typing import Any

#: Seconds between two plain status lines of one task under CI.
CI_PERIOD_S = 10.0
#: Shortest time between two redraws of the live line.
_REDRAW_S = 0.1


class Display:
    """A progress callable for the stages (see :mod:`stlmission.kernel.progress`).

    Parameters
    ----------
    verbosity
        The global verbosity: 0 (``-q``) shows nothing.
    lines_level
        The verbosity from which log lines are printed (status needs only 1).
    """

    def __init__(self, verbosity: int, lines_level: int = 1) -> None:
        self.verbosity = verbosity
        self.lines = verbosity >= lines_level
        interactive = sys.stderr.isatty() and os.environ.get("TERM") != "dumb"
        self.ci = bool(os.environ.get("CI")) and verbosity >= 1
        self.live = verbosity >= 1 and interactive and not self.ci
        self._bar: Any = None
        self._tasks: dict[str, Any] = {}
        self._last_line: dict[str, float] = {}
        self._started: dict[str, float] = {}
        self._drawn = 0.0

    def __call__(self, line: str) -> None:
        if self.lines:
            self.say(line)

    def say(self, line: str) -> None:
        """Print ``line`` whatever ``lines_level`` (a warning), above the live line."""
        if self.verbosity < 1:
            return
        if self._bar is not None:
            self._bar.console.print(line, markup=False, highlight=False, soft_wrap=True)
        else:
            print(line, file=sys.stderr, flush=True)

    def status(self, task: str, text: str, fraction: float | None = None) -> None:
        now = time.perf_counter()
        self._started.setdefault(task, now)
        if self.ci:
            if now - self._last_line.setdefault(task, now) >= CI_PERIOD_S:
                self._last_line[task] = now
                elapsed = now - self._started[task]
                print(f"{task}: {text} ({elapsed:.0f} s)", file=sys.stderr, flush=True)
            return
        if not self.live:
            return
        bar = self._ensure_bar()
        total = 1.0 if fraction is not None else None
        if task not in self._tasks:
            self._tasks[task] = bar.add_task(task, total=total)
        bar.update(
            self._tasks[task],
            description=f"{task}: {text}",
            completed=fraction if fraction is not None else 0,
            total=total,
        )
        if now - self._drawn >= _REDRAW_S:
            self._drawn = now
            bar.refresh()

    def finished(self, task: str) -> None:
        self._started.pop(task, None)
        self._last_line.pop(task, None)
        if self._bar is not None and task in self._tasks:
            self._bar.remove_task(self._tasks.pop(task))
            self._bar.refresh()

    def _ensure_bar(self) -> Any:
        if self._bar is None:
            from rich.console import Console  # comes with typer
            from rich.progress import (
                BarColumn,
                Progress,
                SpinnerColumn,
                TextColumn,
                TimeElapsedColumn,
            )

            self._bar = Progress(
                SpinnerColumn(),
                TextColumn("{task.description}", markup=False),
                BarColumn(bar_width=20),
                TimeElapsedColumn(),
                console=Console(stderr=True),
                transient=True,
                auto_refresh=False,
            )
            self._bar.start()
        return self._bar

    def close(self) -> None:
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
            self._tasks.clear()

    def __enter__(self) -> Display:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        error: BaseException | None,
        trace: TracebackType | None,
    ) -> None:
        self.close()
