"""``stlmission report``: exit codes, formats, schema validation and byte round trip."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stlmission.kernel.artefacts import (
    dumps,
    load_document,
    make_document,
    make_provenance,
    write_document,
)
from stlmission.report import Report
from tests.report.handmade import handmade_plan


def _write_plan(path: Path, **kwargs: float) -> Path:
    plan = handmade_plan(**kwargs)
    write_document(make_document("plan", plan.to_dict(), make_provenance("refine")), path)
    return path


@pytest.fixture(scope="module")
def good_plan(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return _write_plan(tmp_path_factory.mktemp("good") / "plan.json")


def test_satisfied_plan_exits_0_and_validates(cli, good_plan: Path, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "report.json"
    result = cli("report", str(good_plan), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert "report satisfied" in result.stderr
    data = json.loads(out.read_text())
    assert data["schema"] == "stlmission/report" and data["satisfied"] is True
    assert data["within_margin"] is True
    assert data["robustness"] == pytest.approx(0.2)
    assert {c["name"] for c in data["clauses"]} >= {"separation_uav1_uav2", "home_uav1"}
    assert set(data["timings"]) >= {"total_s"}
    checked = cli("validate", str(good_plan), str(out))
    assert checked.returncode == 0, checked.stderr
    assert "linked to" in checked.stderr
    # Round trip: load -> dump gives the same bytes, and the typed Report survives.
    doc = load_document(out, "report")
    assert dumps(doc.data) == out.read_text()
    report = Report.from_dict(doc.data)
    body = make_document("report", report.to_dict(), doc.provenance)
    assert dumps(body) == out.read_text()


def test_unsatisfied_plan_exits_4_after_writing(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    plan = _write_plan(tmp_path / "plan.json", offset_m=0.5)
    out = tmp_path / "report.json"
    result = cli("report", str(plan), "-o", str(out), "--format", "text")
    assert result.returncode == 4
    data = json.loads(out.read_text())
    assert data["satisfied"] is False and data["within_margin"] is False
    assert data["reason"].startswith("clause separation_uav1_uav2")
    assert "Mission mockup_2uav: NOT satisfied" in result.stderr and "✗" in result.stderr
    assert "separation_uav1_uav2" in result.stderr
    error = f"stlmission: error: the plan is NOT satisfied: {data['reason']}"
    assert result.stderr.rstrip().endswith(error)


def test_satisfied_but_not_within_margin_exits_4_naming_the_clause(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    """0 <= ρ < ζ: satisfied, not within margin, exit 4 (#30: exit 0 only within ζ)."""
    plan = _write_plan(tmp_path / "plan.json", offset_m=0.17)  # separation 0.03 m < ζ 0.05
    out = tmp_path / "report.json"
    result = cli("report", str(plan), "-o", str(out), "--json")
    assert result.returncode == 4, result.stderr
    data = json.loads(out.read_text())
    assert 0 <= data["robustness"] < data["robustness_threshold"]
    assert data["satisfied"] is True and data["within_margin"] is False
    (clause,) = [c for c in data["clauses"] if c["name"] == "separation_uav1_uav2"]
    assert clause["satisfied"] is True and clause["within_margin"] is False
    summary = json.loads(result.stdout)
    assert summary["exit_code"] == 4 and summary["verdict"] == "fail"
    assert summary["satisfied"] is True and summary["within_margin"] is False
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the plan is satisfied but not within margin: ")
    assert "clause separation_uav1_uav2" in last and "< ζ 0.05" in last


def test_markdown_to_stdout(cli, good_plan: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("report", str(good_plan), "--format", "markdown", "-o", "-")
    assert result.returncode == 0, result.stderr
    text = result.stdout
    assert text.startswith("## Mission mockup_2uav: satisfied and within margin")
    assert "| clause | kind | drone | robustness (m) | at samples (m) | worst t (s) | ok |" in text
    assert "| separation_uav1_uav2 | separation | uav1, uav2 | 0.2 | 0.2 | 8.00 | ✓ |" in text
    assert "### Checks" in text and "### Durations" in text


def test_json_to_stdout_and_bad_format(cli, good_plan: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("report", str(good_plan), "--rate-hz", "20")
    assert result.returncode == 0
    assert json.loads(result.stdout)["checks"]["rate_hz"] == 20
    bad = cli("report", str(good_plan), "--format", "html")
    assert bad.returncode == 2 and "--format" in bad.stderr
