"""End to end through the installed CLI: the chain of stages, `run`, determinism, exit codes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from .conftest import MISSIONS, run_cli

MOCKUP = MISSIONS / "mockup_2uav.yaml"
ARTEFACTS = ("targets.json", "allocation.json", "plan.json", "report.json")


def without_timings(path: Path) -> dict[str, object]:
    data = json.loads(path.read_text())
    data.pop("timings", None)
    return data


@pytest.fixture(scope="module")
def mockup_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("run")
    result = run_cli("run", str(MOCKUP), "-o", str(out), "--json", "--no-fly")
    assert result.returncode == 0, result.stderr
    summary = json.loads(result.stdout)
    assert summary["verdict"] == "pass" and summary["exit_code"] == 0
    assert summary["artefacts"]["plan"] == str(out / "plan.json")
    assert summary["artefacts"]["figures"] == str(out / "figures")
    report = json.loads((out / "report.json").read_text())
    assert summary["robustness"] == report["robustness"]
    return out


def test_run_writes_every_artefact_and_figure(mockup_run: Path) -> None:
    for name in ARTEFACTS:
        assert (mockup_run / name).is_file()
    figures = sorted(p.name for p in (mockup_run / "figures").iterdir())
    assert figures == [
        "coverage.png",  # the camera's coverage of every blade side
        "dynamics.png",
        "gantt.png",
        "robustness.png",
        "trajectories_3d.png",
        "trajectories_views.png",
    ]
    plan = json.loads((mockup_run / "plan.json").read_text())
    assert plan["satisfied"] is True and plan["within_margin"] is True
    assert plan["robustness"] >= plan["robustness_threshold"] > 0
    assert plan["robustness"] >= plan["initial_robustness"]
    report = json.loads((mockup_run / "report.json").read_text())
    assert report["satisfied"] is True and report["within_margin"] is True
    assert report["robustness"] == pytest.approx(plan["robustness"], abs=1e-9)
    # --no-fly: the mission's flight section is not flown, and the report says so
    assert "flight" not in report
    assert [n for n in report["notes"] if n.startswith("not flown (run --no-fly)")]


def test_run_output_is_a_valid_chain(mockup_run: Path) -> None:
    result = run_cli("validate", *(str(mockup_run / n) for n in ARTEFACTS))
    assert result.returncode == 0, result.stderr
    assert "linked to" in result.stderr


def test_single_commands_chain_to_the_same_bytes_as_run(mockup_run: Path, tmp_path: Path) -> None:
    steps = [
        ("targets", str(MOCKUP), "targets.json"),
        ("allocate", "targets.json", "allocation.json"),
        ("refine", "allocation.json", "plan.json"),
        ("report", "plan.json", "report.json"),
    ]
    for command, source, target in steps:
        source_path = source if command == "targets" else str(tmp_path / source)
        result = run_cli("-q", command, source_path, "-o", str(tmp_path / target))
        assert result.returncode == 0, result.stderr
        ran = without_timings(mockup_run / target)
        if command == "report":  # only run knows the mission's flight section it skipped
            notes = [n for n in ran["notes"] if not n.startswith("not flown (run --no-fly)")]  # type: ignore[attr-defined]
            assert len(notes) == len(ran["notes"]) - 1  # type: ignore[arg-type]
            ran["notes"] = notes
        assert without_timings(tmp_path / target) == ran


def test_stages_pipe_through_stdin_and_stdout(tmp_path: Path) -> None:
    targets = run_cli("targets", str(MOCKUP), "-o", "-")
    assert targets.returncode == 0
    allocation = run_cli("-q", "allocate", "-", "-o", "-", stdin=targets.stdout)
    assert allocation.returncode == 0, allocation.stderr
    assert json.loads(allocation.stdout)["schema"] == "stlmission/allocation"


def test_validate_reports_a_broken_chain(mockup_run: Path, tmp_path: Path) -> None:
    other = tmp_path / "other_targets.json"
    data = json.loads((mockup_run / "targets.json").read_text())
    data["obstacle_volume_ratio"] += 1.0
    other.write_text(json.dumps(data))
    result = run_cli("validate", str(other), str(mockup_run / "allocation.json"))
    assert result.returncode == 2
    assert "was made from another targets" in result.stderr


def test_infeasible_deadline_exits_3_and_writes_no_allocation(tmp_path: Path) -> None:
    mission = yaml.safe_load(MOCKUP.read_text())
    mission["horizon_s"] = 12.0
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(mission))
    out = tmp_path / "out"
    result = run_cli("run", str(path), "-o", str(out))
    assert result.returncode == 3, result.stderr
    assert "cannot be done" in result.stderr and "horizon_s = 12 s" in result.stderr
    assert "Traceback" not in result.stderr
    assert not (out / "allocation.json").exists()


def test_plan_below_its_margin_exits_4_and_is_marked(tmp_path: Path) -> None:
    """0 <= ρ < ζ: the plan is satisfied but not within margin, and run exits 4 naming the
    clause (#30: exit 0 only when the requirement the user set holds)."""
    mission = yaml.safe_load(MOCKUP.read_text())
    # A threshold above what the target boxes allow (half-size 0.25 m) cannot be met.
    mission["robustness_threshold"] = 0.3
    path = tmp_path / "strict.yaml"
    path.write_text(yaml.safe_dump(mission))
    out = tmp_path / "out"
    result = run_cli("run", str(path), "-o", str(out), "--no-plots", "--no-fly")
    assert result.returncode == 4, result.stderr
    plan = json.loads((out / "plan.json").read_text())
    assert 0 <= plan["robustness"] < 0.3
    assert plan["satisfied"] is True and plan["within_margin"] is False
    assert "below the threshold" in plan["reason"]
    report = json.loads((out / "report.json").read_text())
    assert report["satisfied"] is True and report["within_margin"] is False
    last = result.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the plan is satisfied but not within margin: ")
    assert "clause " in last and "< ζ 0.3" in last and len(last) < 300
    assert "plan satisfied but not within margin" in result.stderr
    refined = run_cli("refine", str(out / "allocation.json"), "-o", str(tmp_path / "p.json"))
    assert refined.returncode == 4, refined.stderr
    last = refined.stderr.strip().splitlines()[-1]
    assert last.startswith("stlmission: error: the plan is satisfied but not within margin: ")
    assert "below the threshold 0.3: clause " in last


def test_two_runs_give_identical_artefacts(mockup_run: Path, tmp_path: Path) -> None:
    result = run_cli("-q", "run", str(MOCKUP), "-o", str(tmp_path), "--no-plots", "--no-fly")
    assert result.returncode == 0, result.stderr
    for name in ARTEFACTS:
        assert without_timings(tmp_path / name) == without_timings(mockup_run / name), name


@pytest.mark.slow
def test_full_scale_mission_plans_and_certifies(tmp_path: Path) -> None:
    result = run_cli("run", str(MISSIONS / "nrel5mw_3uav.yaml"), "-o", str(tmp_path))
    assert result.returncode == 0, result.stderr
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["satisfied"] is True and report["within_margin"] is True
    assert all(c["within_margin"] for c in report["clauses"])


def test_mesh_file_mission_plans_like_the_parametric_one(tmp_path: Path) -> None:
    result = run_cli(
        "run", str(MISSIONS / "mockup_2uav_mesh.yaml"), "-o", str(tmp_path), "--no-plots"
    )
    assert result.returncode == 0, result.stderr
    targets = json.loads((tmp_path / "targets.json").read_text())
    assert targets["structure"]["kind"] == "mesh"
    assert targets["structure"]["path"] == "meshes/mockup_turbine.stl"
    report = json.loads((tmp_path / "report.json").read_text())
    assert report["satisfied"] is True and report["within_margin"] is True
    # The clearance to the real mesh was measured, not skipped.
    assert report["checks"]["structure"]["min_m"] >= 0.2
    # No flight section: nothing was skipped, no note says so.
    assert not [n for n in report["notes"] if n.startswith("not flown")]


def test_library_run_writes_what_the_cli_run_writes(mockup_run: Path, tmp_path: Path) -> None:
    """``pipeline.run_stages`` is the whole of ``run``: the CLI only adds options and exit codes
    (``fly=False`` is ``--no-fly``).

    In a fresh interpreter with one BLAS thread, as ``stlmission`` runs (see ``cli.main``).
    """
    import os
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from pathlib import Path\n"
        "from stlmission.model.mission_parsing import load_mission\n"
        "from stlmission.application.stages import load_plan_input, run_stages\n"
        "lines = []\n"
        "out = Path(sys.argv[2])\n"
        "mission = load_mission(sys.argv[1])\n"
        "result = run_stages(mission, out, progress=lines.append, fly=False)\n"
        "assert result.report.passed and set(result.stage_times_s) == "
        "{'targets', 'allocate', 'refine', 'report'}\n"
        "assert lines[0].startswith('[targets] done in '), lines\n"
        "doc, plan = load_plan_input(str(out / 'plan.json'))\n"
        "assert doc.kind == 'plan' and plan.robustness == result.plan.robustness\n"
    )
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
    result = subprocess.run(
        [sys.executable, "-c", code, str(MOCKUP), str(tmp_path)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert result.returncode == 0, result.stderr
    for name in ARTEFACTS:
        assert without_timings(tmp_path / name) == without_timings(mockup_run / name), name
    assert not (tmp_path / "figures").exists()
