"""Conventions every command follows: global options anywhere, one-line usage errors,
choices in the help, ``--json`` summaries and ``--junit`` reports."""

from __future__ import annotations

import json
import re
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

from stlmission.cli.base import hoist_global_options
from stlmission.export.qgc import FIRMWARE_TYPES
from stlmission.export.writer import FORMATS
from stlmission.fly.flight import INTEGRATORS
from stlmission.kernel.artefacts import make_document, make_provenance, write_document
from stlmission.plots import FIGURE_FORMATS
from stlmission.report.render import REPORT_FORMATS
from tests.report.handmade import handmade_plan

from .conftest import MISSIONS

MOCKUP = MISSIONS / "mockup_2uav.yaml"


def write_plan(path: Path, **kwargs: float) -> Path:
    plan = handmade_plan(**kwargs)
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    return path


def test_global_options_are_moved_before_the_command() -> None:
    assert hoist_global_options(["run", "m.yaml", "-o", "out", "-q", "--debug"]) == [
        "-q",
        "--debug",
        "run",
        "m.yaml",
        "-o",
        "out",
    ]
    assert hoist_global_options(["validate", "--", "-q"]) == ["validate", "--", "-q"]


def test_global_options_work_after_the_subcommand(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    before = cli("validate", str(MOCKUP))
    assert before.returncode == 0 and "ok (mission" in before.stderr
    quiet = cli("validate", str(MOCKUP), "-q")
    assert quiet.returncode == 0 and quiet.stderr == ""
    missing = str(tmp_path / "absent.json")
    assert "Traceback" in cli("validate", missing, "--debug").stderr


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (
            ["export", "p.json", "-o", "x", "--rate-hz", "fast"],
            "--rate-hz: expected a number, got 'fast'",
        ),
        (
            ["export", "p.json", "-o", "x", "--format", "kml"],
            "--format: expected one of csv, poly, px4, qgc, wpml, got 'kml'",
        ),
        (
            ["plot", "p.json", "-o", "x", "--format", "gif"],
            "--format: expected one of png, svg, pdf",
        ),
        (["run", str(MOCKUP), "--bogus"], "No such option: --bogus"),
        (["nope"], "No such command 'nope'"),
    ],
)
def test_usage_errors_are_one_line_and_exit_2(cli, args: list[str], message: str) -> None:  # type: ignore[no-untyped-def]
    result = cli(*args)
    assert result.returncode == 2
    assert result.stderr.startswith("stlmission: error: ")
    assert result.stderr.count("\n") == 1, result.stderr
    assert message in result.stderr


@pytest.mark.parametrize(
    ("command", "option", "choices"),
    [
        ("export", "--format", FORMATS),
        ("export", "--firmware", tuple(FIRMWARE_TYPES)),
        ("report", "--format", REPORT_FORMATS),
        ("plot", "--format", FIGURE_FORMATS),
        ("fly", "--integrator", INTEGRATORS),
    ],
)
def test_help_lists_the_choices_the_library_accepts(  # type: ignore[no-untyped-def]
    cli, command: str, option: str, choices: tuple[str, ...]
) -> None:
    """The CLI spells its choices out (for the help and the instant start-up): they must
    be the library's, or a new format would be refused at the door."""
    text = cli(command, "--help").stdout
    listed = re.search(rf"{option} <([a-z0-9|-]+)>", text)
    assert listed is not None, text
    assert set(listed.group(1).split("|")) == set(choices)


def test_help_sentences_are_not_cut(cli) -> None:  # type: ignore[no-untyped-def]
    text = cli("--help", stdin=None).stdout
    commands = text.split("Commands:")[1]
    assert "..." not in commands, commands
    assert "pip install -c constraints.txt '.[fly]'" in " ".join(
        cli("fly", "--help").stdout.split()
    )


def test_report_json_summary_and_junit(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = write_plan(tmp_path / "good.json")
    junit = tmp_path / "good.xml"
    result = cli(
        "report", str(good), "-o", str(tmp_path / "r.json"), "--json", "--junit", str(junit)
    )
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["verdict"] == "pass" and summary["exit_code"] == 0
    assert summary["robustness"] == pytest.approx(0.2)
    assert summary["artefacts"] == {"report": str(tmp_path / "r.json"), "junit": str(junit)}
    suite = ET.parse(junit).getroot().find("testsuite")
    assert suite is not None
    names = [c.get("name") for c in suite.iter("testcase")]
    assert {"verdict", "separation_uav1_uav2", "home_uav1", "separation"} <= set(names)
    assert suite.get("failures") == "0" and suite.get("tests") == str(len(names))

    bad = write_plan(tmp_path / "bad.json", offset_m=0.5)
    junit = tmp_path / "bad.xml"
    result = cli(
        "report", str(bad), "-o", str(tmp_path / "b.json"), "--json", "--junit", str(junit)
    )
    assert result.returncode == 4
    summary = json.loads(result.stdout)
    assert summary["verdict"] == "fail" and summary["exit_code"] == 4
    assert summary["reason"].startswith("clause separation_uav1_uav2")
    cases = {c.get("name"): c for c in ET.parse(junit).getroot().iter("testcase")}
    failure = cases["separation_uav1_uav2"].find("failure")
    assert failure is not None and "robustness" in (failure.get("message") or "")
    assert cases["home_uav1"].find("failure") is None
    assert cases["verdict"].find("failure") is not None


def test_json_needs_stdout(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = write_plan(tmp_path / "good.json")
    result = cli("report", str(good), "--json")
    assert result.returncode == 2
    summary = json.loads(result.stdout)
    assert summary == {
        "command": "report",
        "error": "--json prints the summary on stdout: write the artefact with -o FILE",
        "exit_code": 2,
        "verdict": "error",
    }


def test_validate_json_and_junit_name_every_file(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    good = write_plan(tmp_path / "plan.json")
    broken = tmp_path / "broken.json"
    broken.write_text('{"schema": "stlmission/plan"}')
    junit = tmp_path / "v.xml"
    args = [str(MOCKUP), str(good), str(broken)]
    result = cli("validate", *args, "--json", "--junit", str(junit))
    assert result.returncode == 2
    summary = json.loads(result.stdout)
    assert summary["verdict"] == "fail" and summary["exit_code"] == 2
    assert [f["ok"] for f in summary["files"]] == [True, True, False]
    cases = list(ET.parse(junit).getroot().iter("testcase"))
    assert [c.get("name") for c in cases] == args
    failure = cases[2].find("failure")
    assert failure is not None and str(broken) in (failure.get("message") or "")
    assert cases[0].find("failure") is None
    ok = cli("validate", str(MOCKUP), "--json")
    assert ok.returncode == 0 and json.loads(ok.stdout)["verdict"] == "pass"
