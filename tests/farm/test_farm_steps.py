"""The farm in steps (``stlmission farm --schedule-only``, ``--sortie NAME``,
``--assemble``), as a workflow manager runs them: the schedule artefact, its checks and
the one-line errors of each step. The steps end to end, through the Snakemake workflow
and against ``stlmission farm``'s bytes, are in tests/test_study_scripts.py (slow)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest
import yaml

from stlmission.application.farm_steps import SCHEDULE_FILE, read_schedule, sortie_names
from stlmission.kernel.errors import ArtefactError
from stlmission.model.farm_parsing import load_farm
from tests.conftest import run_cli

TINY = Path(__file__).with_name("tiny_farm.yaml")


@pytest.fixture(scope="module")
def scheduled(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("steps") / "farm"
    done = run_cli("farm", str(TINY), "-o", str(out), "--schedule-only")
    assert done.returncode == 0, done.stderr
    assert "4 sorties scheduled" in done.stderr
    return out


def test_the_schedule_is_an_artefact_of_its_farm(cli: Any, scheduled: Path) -> None:
    path = scheduled / SCHEDULE_FILE
    done = cli("validate", str(TINY), str(path))
    assert done.returncode == 0, done.stderr
    assert "farm_schedule 1.0, linked to" in done.stderr
    farm = load_farm(TINY)
    schedule = read_schedule(path, farm)
    names = sortie_names(path)
    assert sorted(names) == ["ta_s1", "ta_s2", "tb_s1", "tb_s2"]
    assert [s.name for s in schedule.day.sorties] == names
    # Every task of every turbine in exactly one sortie, each sortie within its battery.
    for t in farm.turbines:
        done_tasks = [n for s in schedule.day.sorties if s.turbine == t.name for n in s.tasks]
        site = farm.site_mission(t)
        assert sorted(done_tasks) == sorted(
            [p.name for p in site.pylon.targets] if site.pylon else []
        )
    usable = {d.name: d.battery.usable_s for d in farm.fleet}
    assert all(s.duration_s <= usable[s.drone] for s in schedule.day.sorties)
    assert not (scheduled / "sorties").exists() and not (scheduled / "farm_plan.json").exists()


def test_a_schedule_of_another_farm_is_refused(scheduled: Path, tmp_path: Path) -> None:
    data = yaml.safe_load(TINY.read_text())
    data["safety"]["separation_m"] = 2.5
    other = tmp_path / "other.yaml"
    other.write_text(yaml.safe_dump(data))
    with pytest.raises(ArtefactError, match=r"provenance.inputs.farm: made from another farm"):
        read_schedule(scheduled / SCHEDULE_FILE, load_farm(other))
    done = run_cli("farm", str(other), "-o", str(scheduled), "--sortie", "ta_s1")
    assert done.returncode == 2
    assert done.stderr.strip().endswith("made from another farm")
    assert len(done.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--sortie", "tc_s1"], "--sortie tc_s1: not a sortie of"),
        (["--sortie", "ta_s1", "--assemble"], "expected one at most"),
    ],
)
def test_bad_step_options_are_one_line(scheduled: Path, args: list[str], message: str) -> None:
    done = run_cli("farm", str(TINY), "-o", str(scheduled), *args)
    assert done.returncode == 2, done.stderr
    assert message in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (scheduled / "sorties" / "tc_s1").exists()


def test_assemble_needs_every_sortie(scheduled: Path) -> None:
    done = run_cli("farm", str(TINY), "-o", str(scheduled), "--assemble", "--no-plots")
    assert done.returncode == 2, done.stderr  # a sortie's plan.json is missing
    assert "plan.json" in done.stderr and len(done.stderr.strip().splitlines()) == 1
    assert not (scheduled / "farm_plan.json").exists()
