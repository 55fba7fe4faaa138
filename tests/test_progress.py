"""Progress: a plain callable gets log lines only; the CLI display adds live status."""

from __future__ import annotations

import pytest

from stlmission.cli.progress import Display
from stlmission.kernel.progress import finished, status


def test_status_is_a_no_op_for_a_plain_callable() -> None:
    lines: list[str] = []
    status(lines.append, "refine", "iteration 3")
    finished(lines.append, "refine")
    status(None, "refine", "iteration 3")
    assert lines == []


def test_display_off_a_terminal_prints_lines_but_no_status(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.delenv("CI", raising=False)
    shown = Display(verbosity=1)
    status(shown, "simulate", "t = 1 s")
    shown("a log line")
    shown.close()
    assert capsys.readouterr().err == "a log line\n"


def test_display_under_ci_prints_a_status_line_every_period(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CI", "true")
    clock = iter([0.0, 1.0, 11.0, 12.0, 22.0])
    monkeypatch.setattr("stlmission.cli.progress.time.perf_counter", lambda: next(clock))
    shown = Display(verbosity=1, lines_level=2)
    for step in range(5):
        status(shown, "simulate", f"step {step}", step / 5)
    shown("only at -v")
    err = capsys.readouterr().err.splitlines()
    assert err == ["simulate: step 2 (11 s)", "simulate: step 4 (22 s)"]


def test_display_under_ci_is_silent_for_a_task_shorter_than_a_period(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CI", "true")
    clock = iter([0.0, 9.0])
    monkeypatch.setattr("stlmission.cli.progress.time.perf_counter", lambda: next(clock))
    shown = Display(verbosity=1)
    status(shown, "targets", "loading the structure")
    status(shown, "targets", "extracting the tasks")
    finished(shown, "targets")
    assert capsys.readouterr().err == ""


def test_quiet_display_prints_nothing(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setenv("CI", "true")
    shown = Display(verbosity=0)
    status(shown, "fly", "uav1")
    shown("line")
    shown.say("warning")
    assert capsys.readouterr().err == ""
