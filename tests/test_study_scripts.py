"""Checks of the Snakemake workflow in workflow/ (its helper scripts, its config reader,
its dry runs and lint): fast ones without solver runs, and (slow) a two-cell study of the
mock-up mission through the installed CLI. The benchmarks' are in tests/benchmarks/."""

from __future__ import annotations

import csv
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from types import ModuleType

import pytest
import yaml

from stlmission.model.mission_parsing import load_mission
from tests.conftest import run_cli

ROOT = Path(__file__).resolve().parent.parent
WORKFLOW = ROOT / "workflow"
STUDY = WORKFLOW / "scripts"
CONFIG = ROOT / "config"
BASE = ROOT / "missions" / "nrel5mw_3uav.yaml"


def _module(path: Path) -> ModuleType:
    spec = importlib.util.spec_from_file_location(f"_test_{path.stem}", path)
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def collect() -> ModuleType:
    return _module(STUDY / "collect.py")


@pytest.fixture(scope="module")
def study_config() -> ModuleType:
    return _module(STUDY / "study_config.py")


def test_make_case(tmp_path: Path) -> None:
    out = tmp_path / "case" / "mission.yaml"
    cmd = [sys.executable, str(STUDY / "make_case.py"), str(BASE), str(out)]
    subprocess.run([*cmd, "--drones", "6", "--separation", "8", "--horizon", "600"], check=True)
    mission = load_mission(out)
    assert [d.name for d in mission.fleet] == [f"uav{k}" for k in range(1, 7)]
    assert mission.safety.separation_m == 8.0
    assert mission.horizon_s == 600.0
    base = yaml.safe_load(BASE.read_text())
    # The fleet cycles over the base airframes; the tasks are the base mission's.
    assert list(mission.fleet[3].max_velocity_mps) == base["fleet"][0]["max_velocity_mps"]
    assert len(mission.pylon.targets) == len(base["tasks"]["pylon"]["targets"])
    bad = subprocess.run(
        [*cmd, "--drones", "2", "--separation", "20"], capture_output=True, text=True
    )
    assert bad.returncode == 2 and "home-spacing" in bad.stderr
    # The optional sweep axes: margin ζ, standoff and scan speed.
    axes = ["--margin", "0.3", "--standoff", "10", "--scan-speed", "1"]
    subprocess.run([*cmd, "--drones", "2", "--separation", "5", *axes], check=True)
    mission = load_mission(out)
    assert mission.robustness_threshold == 0.3
    assert mission.pylon.standoff_m == mission.blades.standoff_m == 10.0
    assert mission.blades.max_scan_speed_mps == 1.0


def _fake_cli(tmp_path: Path, code: int) -> Path:
    """A stand-in for the CLI that writes its -o file and exits with ``code``."""
    cli = tmp_path / f"fake{code}"
    cli.write_text(
        "#!/bin/sh\n"
        'while [ $# -gt 0 ]; do [ "$1" = -o ] && { echo "{}" > "$2"; }; shift; done\n'
        f"echo 'stlmission: error: fake {code}' >&2\nexit {code}\n"
    )
    cli.chmod(0o755)
    return cli


@pytest.mark.skipif(shutil.which("sh") is None, reason="needs a POSIX shell")
def test_run_stage_records_results_and_fails_on_errors(tmp_path: Path) -> None:
    stage = "sh", str(STUDY / "run_stage.sh")
    status = tmp_path / "allocate.status"
    for code in (0, 3, 4):
        subprocess.run(
            [*stage, str(_fake_cli(tmp_path, code)), "allocate", "in", str(tmp_path / "a.json"),
             str(status)],
            check=True,
        )  # fmt: skip
        assert status.read_text().split()[:2] == ["allocate", str(code)]
        # Exit 3 leaves an empty artefact (the rule's declared output); 0 and 4 keep it.
        assert (tmp_path / "a.json").read_text() == ("" if code == 3 else "{}\n")
    # Downstream of an infeasible stage: skipped, not run.
    (tmp_path / "p.json").write_text("stale")
    status.write_text("allocate 3 1.0\n")
    refine = tmp_path / "refine.status"
    subprocess.run(
        [*stage, str(_fake_cli(tmp_path, 0)), "refine", "a.json", str(tmp_path / "p.json"),
         str(refine), str(status)],
        check=True,
    )  # fmt: skip
    assert refine.read_text().split() == ["refine", "skipped", "allocate:3"]
    assert (tmp_path / "p.json").read_text() == ""  # no stale artefact
    # A real error (bad input, a bug) stops make.
    bad = subprocess.run(
        [*stage, str(_fake_cli(tmp_path, 2)), "refine", "a.json", str(tmp_path / "p.json"),
         str(refine)],
        capture_output=True,
    )  # fmt: skip
    assert bad.returncode == 2 and not refine.exists()


def test_collect_reads_statuses(collect: ModuleType, tmp_path: Path) -> None:
    case = tmp_path / "d1_s5"
    case.mkdir()
    subprocess.run(
        [sys.executable, str(STUDY / "make_case.py"), str(BASE), str(case / "mission.yaml"),
         "--drones", "1", "--separation", "5"],
        check=True,
    )  # fmt: skip
    (case / "targets.status").write_text("targets 0 1.0\n")
    (case / "allocate.status").write_text("allocate 3 2.0\n")
    (case / "allocate.log").write_text("stlmission: error: uav1 would return at 524 s\n")
    (case / "refine.status").write_text("refine skipped allocate:3\n")
    (case / "report.status").write_text("report skipped refine:skipped\n")
    out = tmp_path / "results.csv"
    rows = collect.write_csv(out, [case])
    assert rows[0]["status"] == "infeasible"
    assert rows[0]["reason"] == "uav1 would return at 524 s"
    assert rows[0]["drones"] == 1 and rows[0]["separation_m"] == 5.0
    assert out.read_text().startswith("kind,case,mission,drones,separation_m")
    pytest.importorskip("matplotlib")
    collect.draw_figure(out, tmp_path / "study.png")
    assert (tmp_path / "study.png").stat().st_size > 0


def test_run_stage_passes_options(tmp_path: Path) -> None:
    cli = tmp_path / "echo_cli"
    cli.write_text(f'#!/bin/sh\necho "$@" > {tmp_path}/args\n')
    cli.chmod(0o755)
    status = tmp_path / "simulate.status"
    subprocess.run(
        ["sh", str(STUDY / "run_stage.sh"), str(cli), "simulate", "plan.json", "sim.json",
         str(status), "-", "--seed", "3", "--events", "wind.yaml"],
        check=True,
    )  # fmt: skip
    assert (tmp_path / "args").read_text().split() == [
        "-q", "simulate", "plan.json", "-o", "sim.json", "--seed", "3", "--events", "wind.yaml"
    ]  # fmt: skip
    assert status.read_text().split()[:2] == ["simulate", "0"]


def test_make_case_home_layout(tmp_path: Path) -> None:
    out = tmp_path / "mission.yaml"
    subprocess.run(
        [sys.executable, str(STUDY / "make_case.py"), str(ROOT / "missions" / "mockup_2uav.yaml"),
         str(out), "--drones", "3", "--separation", "0.8", "--home-spacing", "2", "--home-y",
         "-4", "--home-z", "0.5", "--workspace-margin", "1"],
        check=True,
    )  # fmt: skip
    mission = load_mission(out)
    assert [tuple(d.home_m) for d in mission.fleet] == [
        (-2.0, -4.0, 0.5), (0.0, -4.0, 0.5), (2.0, -4.0, 0.5)
    ]  # fmt: skip
    # The homes fit in the arena: the workspace stays the base mission's.
    assert tuple(mission.workspace.lo) == (-6.0, -6.0, 0.0)


def test_make_scenario_is_a_valid_scenario(tmp_path: Path) -> None:
    from stlmission.simulation import load_scenario

    out = tmp_path / "strong.yaml"
    cmd = [sys.executable, str(STUDY / "make_scenario.py"), str(out), "--name", "strong"]
    subprocess.run([*cmd, "--gust-std", "0.2", "0.2", "0.1", "--mean", "0.3", "0", "0"],
                   check=True)  # fmt: skip
    scenario = load_scenario(out)
    assert scenario.name == "strong" and scenario.events == ()
    assert scenario.wind.gust_std_mps2 == (0.2, 0.2, 0.1)
    assert scenario.wind.mean_mps2 == (0.3, 0.0, 0.0)
    bad = subprocess.run([*cmd, "--gust-std", "-1", "0", "0"], capture_output=True, text=True)
    assert bad.returncode == 2 and "--gust-std" in bad.stderr


def _merged(*configs: dict) -> dict:
    """The configs merged as Snakemake merges config/config.yaml, --configfile and --config."""
    update_config = pytest.importorskip("snakemake.utils").update_config
    out: dict = {}
    for c in configs:
        update_config(out, c)
    return out


def _shipped() -> dict:
    return yaml.safe_load((CONFIG / "config.yaml").read_text())


def test_shipped_study_config(study_config: ModuleType) -> None:
    study = study_config.load_study(_shipped(), "config/config.yaml", ROOT)
    assert len(study.cases) == 5 * 4  # the fleet-size x separation study
    assert {c.path for c in study.cases} >= {"nrel5mw/h600/d1_s3", "nrel5mw/h600/d6_s12"}
    assert len(study.flights()) == 20 * len(study.winds) * len(study.seeds) > 0
    assert study.margin is None and list(study.groups()) == ["nrel5mw_h600"]
    case = study.case("nrel5mw/h600/d4_s8")
    assert (case.drones, case.separation_m, case.horizon_s) == (4, 8.0, 600.0)
    assert case.mission.tasks == 13
    # Estimates grow with the mission size, and a flight (up to 5 replans) is the longest.
    small, big = study.case("nrel5mw/h600/d1_s3"), study.case("nrel5mw/h600/d6_s3")
    for stage in ("allocate", "refine", "report", "simulate", "margin"):
        assert study_config.runtime_minutes(stage, small) <= study_config.runtime_minutes(
            stage, big
        )
        assert study_config.memory_mb(stage, small) <= study_config.memory_mb(stage, big)
    assert study_config.runtime_minutes("simulate", big) > study_config.runtime_minutes(
        "refine", big
    )


def test_quick_config_merges_on_top_of_the_shipped_one(study_config: ModuleType) -> None:
    quick = yaml.safe_load((CONFIG / "quick.yaml").read_text())
    q = study_config.load_study(_merged(_shipped(), quick), "quick", ROOT)
    assert [c.path for c in q.cases] == [
        "nrel5mw/h600/d2_s5", "nrel5mw/h600/d3_s5", "nrel5mw/h600/d2_s12", "nrel5mw/h600/d3_s12"
    ]  # fmt: skip
    # Inherited from config.yaml: the mission, its home layout and the light wind; the
    # strong wind is set to null, so left out.
    assert q.missions[0].home_spacing_m == 25.0 and [w.name for w in q.winds] == ["light"]
    assert q.seeds == (1,) and q.out == ROOT / "out" / "study-quick"


def test_optional_axes_and_the_margin_study(study_config: ModuleType) -> None:
    extra = {
        "fleets": [2], "separations_m": [5], "margins_m": [0.1, 0.3], "standoffs_m": [8],
        "scan_speeds_mps": [1, 1.5], "flights": None,
        "margin": {"vehicle": "inspection", "wind": "dryden:8,1.5", "flights": 20},
        # --config gives every value as text
        "missions": {"nrel5mw": {"horizons_s": ["600"]}},
    }  # fmt: skip
    study = study_config.load_study(_merged(_shipped(), extra), "x", ROOT)
    assert [c.path for c in study.cases] == [
        "nrel5mw/h600/d2_s5_z0.1_o8_v1", "nrel5mw/h600/d2_s5_z0.1_o8_v1.5",
        "nrel5mw/h600/d2_s5_z0.3_o8_v1", "nrel5mw/h600/d2_s5_z0.3_o8_v1.5",
    ]  # fmt: skip
    assert next(iter(study.groups())) == "nrel5mw_h600_z0.1_o8_v1" and not study.winds
    case = study.case("nrel5mw/h600/d2_s5_z0.3_o8_v1.5")
    assert case.case_options() == ["--margin", "0.3", "--standoff", "8.0", "--scan-speed", "1.5"]
    assert study.margin.cli_args() == [
        "--vehicle", "inspection", "--wind", "dryden:8,1.5", "--flights", "20"
    ]  # fmt: skip
    assert study_config.runtime_minutes("margin", case, flights=59) > study_config.runtime_minutes(
        "margin", case, flights=20
    )


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"fleets": [2, 0]}, "study.yaml: fleets[1]: expected an integer >= 1, got 0"),
        ({"separations_m": [3, "x"]},
         "study.yaml: separations_m[1]: expected a number, got the string 'x'"),
        ({"separations_m": [3, -1]}, "study.yaml: separations_m[1]: expected a number > 0"),
        ({"fleet": [2]}, "study.yaml: (top level): unknown key 'fleet' (did you mean 'fleets'?)"),
        ({"flights": {"winds": {"a b": {"gust_std_mps2": [0, 0, 0]}}, "seeds": [1]}},
         "study.yaml: flights.winds.a b: a wind name is letters"),
        ({"flights": {"winds": {"w": {"gust_std_mps2": [0, -1, 0]}}, "seeds": [1]}},
         "study.yaml: flights.winds.w.gust_std_mps2[1]: expected a number >= 0"),
        ({"missions": {"m": {"base": "missions/none.yaml"}}}, "study.yaml: missions.m.base:"),
        ({"missions": {"m": {"base": "missions/nrel5mw_3uav.yaml", "home_spacing_m": 10}}},
         "study.yaml: missions.m.home_spacing_m: expected >= 2 x the largest separation"),
        ({"missions": {"m": {"base": "missions/nrel5mw_3uav.yaml", "standoff_m": [3]}}},
         "study.yaml: missions.m: unknown key 'standoff_m' (did you mean 'standoffs_m'?)"),
        ({"missions": {"nrel5mw": None}}, "study.yaml: missions: expected at least one mission"),
        ({"options": {"refine": "--max-iterations 5"}},
         "study.yaml: options.refine: expected a list of CLI arguments"),
        ({"margin": {"flights": 0}},
         "study.yaml: margin.flights: expected an integer >= 1, got 0"),
    ],
)  # fmt: skip
def test_study_config_errors(study_config: ModuleType, change: dict, message: str) -> None:
    config = _shipped()
    config.update(change)
    with pytest.raises(study_config.StudyConfigError) as err:
        study_config.load_study(config, "study.yaml", ROOT)
    assert str(err.value).startswith(message), str(err.value)
    assert "\n" not in str(err.value)


def test_collect_flight_rows(collect: ModuleType, tmp_path: Path) -> None:
    root = tmp_path / "out"
    case = root / "nrel5mw" / "h600" / "d2_s5"
    (case / "flights").mkdir(parents=True)
    subprocess.run(
        [sys.executable, str(STUDY / "make_case.py"), str(BASE), str(case / "mission.yaml"),
         "--drones", "2", "--separation", "5", "--horizon", "600"],
        check=True,
    )  # fmt: skip
    for stage in ("targets", "allocate"):
        (case / f"{stage}.status").write_text(f"{stage} 0 1.0\n")
    (case / "allocation.json").write_text(
        json.dumps({"makespan_s": 293.0, "milp": {"status": "optimal", "gap": 0.0},
                    "timings": {"milp_s": 1.0}})
    )  # fmt: skip
    (case / "refine.status").write_text("refine 3 2.0\n")
    (case / "refine.log").write_text("stlmission: error: no feasible plan\n")
    (case / "report.status").write_text("report skipped refine:3\n")
    flights = case / "flights"
    (flights / "strong_seed2.status").write_text("simulate 4 12.5\n")
    (flights / "strong_seed2.log").write_text("stlmission: error: the flown trace violates\n")
    final = {
        "robustness": -0.45,
        "satisfied": False,
        "excluded_tasks": ["pylon_1"],
        "clauses": [{"name": "a", "robustness": 0.2}, {"name": "sep", "robustness": -0.45}],
    }
    (flights / "strong_seed2.json").write_text(
        json.dumps({"final": final, "replans": [{}, {}], "triggers": [{}, {}, {}]})
    )  # fmt: skip
    (flights / "light_seed10.status").write_text("simulate skipped refine:3\n")
    out = tmp_path / "results.csv"
    rows = collect.write_csv(
        out, [case], [flights / "strong_seed2.status", flights / "light_seed10.status"], root
    )
    plan, light, strong = rows
    assert (plan["kind"], plan["case"], plan["mission"]) == (
        "plan",
        "nrel5mw/h600/d2_s5",
        "nrel5mw",
    )
    assert plan["status"] == "infeasible" and plan["reason"] == "no feasible plan"
    assert (light["kind"], light["wind"], light["seed"], light["status"]) == (
        "flight", "light", "10", "skipped"
    )  # fmt: skip
    assert light["reason"] == "no plan to fly: case infeasible (no feasible plan)"
    assert strong["status"] == "unsatisfied" and strong["simulate_wall_s"] == 12.5
    assert (strong["flown_robustness"], strong["replans"], strong["triggers"]) == (-0.45, 2, 3)
    assert strong["excluded_tasks"] == 1 and strong["flown_binding_clause"] == "sep"
    with open(out, newline="") as fh:
        assert [r["kind"] for r in csv.DictReader(fh)] == ["plan", "flight", "flight"]
    pytest.importorskip("matplotlib")
    collect.draw_flights(out, tmp_path / "flights.png", "nrel5mw", "600")
    assert (tmp_path / "flights.png").stat().st_size > 0


# --------------------------------------------------------------------- Snakemake runs

SNAKEMAKE = shutil.which("snakemake") or (
    str(Path(sys.executable).with_name("snakemake"))
    if Path(sys.executable).with_name("snakemake").exists()
    else None
)
needs_snakemake = pytest.mark.skipif(
    SNAKEMAKE is None, reason="snakemake is not installed (pip install '.[study]')"
)


def _mockup_study(tmp_path: Path, **extra: object) -> Path:
    """Two cells of the mock-up mission: 2 drones with a 60 s deadline (plans) and with a
    20 s deadline (infeasible: exit 3), each flown once in light wind. A --configfile
    merged on top of config/config.yaml: its NREL-5MW mission and strong wind left out."""
    # The mock-up without its camera: the study's homes and 60 s deadline leave its pointing
    # clauses below ζ (0.039 < 0.05), and this study is about the workflow, not the camera.
    mission = yaml.safe_load((ROOT / "missions" / "mockup_2uav.yaml").read_text())
    mission.pop("camera")
    for task in ("pylon", "blades"):
        mission["tasks"][task].pop("imaging")
    base = tmp_path / "mockup_2uav.yaml"
    base.write_text(yaml.safe_dump(mission))
    config = {
        "out": str(tmp_path / "out"),
        "missions": {
            "nrel5mw": None,
            "mockup": {"base": str(base), "home_spacing_m": 2,
                       "home_y_m": -4, "home_z_m": 0.5, "workspace_margin_m": 1},
        },
        "fleets": [2],
        "separations_m": [0.8],
        "horizons_s": [60, 20],
        "flights": {"winds": {"light": {"gust_std_mps2": [0.05, 0.05, 0.02]}, "strong": None},
                    "seeds": [1]},
        **extra,
    }  # fmt: skip
    path = tmp_path / "study.yaml"
    path.write_text(yaml.safe_dump(config))
    return path


def _snakemake(
    tmp_path: Path, config: Path, *args: str, env: dict[str, str] | None = None
) -> subprocess.CompletedProcess[str]:
    assert SNAKEMAKE is not None
    return subprocess.run(
        [SNAKEMAKE, "-s", str(WORKFLOW / "Snakefile"), "--cores", "2", "--configfile", str(config),
         "--directory", str(tmp_path), *args],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip


def _jobs(dry_run_output: str) -> dict[str, int]:
    """The "Job stats" table of a dry run: rule -> count."""
    lines = dry_run_output.split("Job stats:")[-1].splitlines()
    jobs = {}
    for line in lines[3:]:
        parts = line.split()
        if len(parts) != 2 or not parts[1].isdigit():
            break
        jobs[parts[0]] = int(parts[1])
    return jobs


@needs_snakemake
def test_snakefile_dry_run_declares_jobs_and_resources(tmp_path: Path) -> None:
    run = _snakemake(tmp_path, _mockup_study(tmp_path), "--dry-run")
    assert run.returncode == 0, run.stderr + run.stdout
    out = run.stdout + run.stderr
    assert _jobs(out) == {
        "mission": 2, "targets": 2, "allocate": 2, "refine": 2, "report": 2, "scenario": 1,
        "simulate": 2, "collect": 1, "figure": 2, "flight_figure": 2, "all": 1, "total": 19,
    }  # fmt: skip
    assert "runtime=" in out and "mem_mb=" in out
    assert "Using workflow specific profile" in out  # keep-going from profiles/default
    # The artefacts are declared outputs, so Snakemake can be asked for one of them.
    plan = tmp_path / "out" / "mockup" / "h60" / "d2_s0.8" / "plan.json"
    run = _snakemake(tmp_path, _mockup_study(tmp_path), "--dry-run", str(plan))
    assert _jobs(run.stdout + run.stderr) == {
        "mission": 1, "targets": 1, "allocate": 1, "refine": 1, "total": 4
    }  # fmt: skip


@needs_snakemake
def test_dry_run_of_the_swept_axes_and_margin_study_on_the_slurm_profile(tmp_path: Path) -> None:
    """Margins x standoffs x scan speeds, a margin study per plan, through the Slurm
    profile with its executor replaced (the Slurm plugin is not needed to list the jobs)."""
    config = _mockup_study(
        tmp_path, horizons_s=[60], margins_m=[0.05, 0.1], standoffs_m=[0.8, 1.0],
        scan_speeds_mps=[0.5], flights=None, margin={"vehicle": "crazyflie", "flights": 3},
    )  # fmt: skip
    run = _snakemake(
        tmp_path, config, "--dry-run", "--profile", str(WORKFLOW / "profiles" / "slurm"),
        "--executor", "dryrun",
    )  # fmt: skip
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert _jobs(out) == {
        "mission": 4, "targets": 4, "allocate": 4, "refine": 4, "report": 4, "margin": 4,
        "collect": 1, "figure": 4, "all": 1, "total": 30,
    }  # fmt: skip
    assert "mockup/h60/d2_s0.8_z0.1_o1_v0.5/margin.json" in out
    margin = out.split("rule margin:")[1].split("rule ")[0]
    assert "mem_mb=" in margin and "runtime=" in margin


@needs_snakemake
def test_snakefile_stops_a_branch_on_exit_2(tmp_path: Path) -> None:
    """A CLI exit 2 (bad input, a bug) fails that job and what depends on it; the other
    case runs to the end (keep-going) and the failed stage's log stays."""
    cli = tmp_path / "fake_cli"
    cli.write_text(
        "#!/bin/sh\n"
        'stage=$2 input=$3 out=$5\n'
        'case $stage-$input in refine-*/h20/*)\n'
        '  echo "stlmission: error: bad input" >&2; exit 2;;\n'
        'esac\n'
        'echo "{}" > "$out"\n'
    )  # fmt: skip
    cli.chmod(0o755)
    config = _mockup_study(tmp_path, stlmission=str(cli), flights=None)
    run = _snakemake(tmp_path, config)
    assert run.returncode != 0
    out = tmp_path / "out" / "mockup"
    assert (out / "h60" / "d2_s0.8" / "report.status").read_text().split()[:2] == ["report", "0"]
    failed = out / "h20" / "d2_s0.8"
    assert not (failed / "refine.status").exists() and not (failed / "report.status").exists()
    assert "bad input" in (failed / "refine.log").read_text()
    assert not (tmp_path / "out" / "results.csv").exists()


@pytest.mark.slow
@needs_snakemake
def test_snakemake_two_cell_study(tmp_path: Path) -> None:
    """The mock-up study end to end through the installed CLI: a plan, an infeasible case
    (a row with its reason, not a broken workflow), flights, the CSV and the figures;
    then a changed refine option re-runs only refine and what follows."""
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    config = _mockup_study(tmp_path)
    run = _snakemake(tmp_path, config, env=env)
    assert run.returncode == 0, run.stderr[-3000:]
    out = tmp_path / "out"
    with open(out / "results.csv", newline="") as fh:
        rows = {(r["kind"], r["case"]): r for r in csv.DictReader(fh)}
    assert set(rows) == {
        ("plan", "mockup/h60/d2_s0.8"), ("plan", "mockup/h20/d2_s0.8"),
        ("flight", "mockup/h60/d2_s0.8"), ("flight", "mockup/h20/d2_s0.8"),
    }  # fmt: skip
    ok = rows["plan", "mockup/h60/d2_s0.8"]
    report = json.loads((out / "mockup/h60/d2_s0.8/report.json").read_text())
    assert ok["status"] == "ok" and ok["satisfied"] == "True"
    assert float(ok["report_robustness"]) == pytest.approx(report["robustness"], abs=1e-9)
    assert float(ok["report_robustness"]) >= 0.05 and float(ok["drones"]) == 2
    bad = rows["plan", "mockup/h20/d2_s0.8"]
    assert bad["status"] == "infeasible" and "horizon_s" in bad["reason"]
    flown = rows["flight", "mockup/h60/d2_s0.8"]
    sim = json.loads((out / "mockup/h60/d2_s0.8/flights/light_seed1.json").read_text())
    assert flown["status"] == ("ok" if sim["final"]["within_margin"] else "unsatisfied")
    assert float(flown["flown_robustness"]) == pytest.approx(sim["final"]["robustness"])
    assert (flown["wind"], flown["seed"]) == ("light", "1")
    skipped = rows["flight", "mockup/h20/d2_s0.8"]
    assert skipped["status"] == "skipped" and "infeasible" in skipped["reason"]
    for name in ("mockup_h60", "mockup_h20", "mockup_h60_flights", "mockup_h20_flights"):
        assert (out / "figures" / f"{name}.png").stat().st_size > 0
    # Nothing changed: nothing to do.
    again = _snakemake(tmp_path, config, "--dry-run", env=env)
    assert "Nothing to be done" in again.stdout + again.stderr
    # A new refine option re-runs refine, report and the flights, not targets or allocate.
    changed = _snakemake(
        tmp_path, config, "--dry-run", "--config", "options={refine: [--max-iterations, '50']}",
        env=env,
    )  # fmt: skip
    jobs = _jobs(changed.stdout + changed.stderr)
    assert {k: jobs.get(k, 0) for k in ("targets", "allocate", "refine", "report", "simulate")} == {
        "targets": 0, "allocate": 0, "refine": 2, "report": 2, "simulate": 2
    }  # fmt: skip


@needs_snakemake
def test_a_bad_config_value_stops_snakemake_with_one_line(tmp_path: Path) -> None:
    run = _snakemake(tmp_path, _mockup_study(tmp_path), "--dry-run", "--config", "fleets=[2,0]")
    out = run.stdout + run.stderr
    assert run.returncode != 0
    line = f"config/config.yaml + {tmp_path}/study.yaml + --config: fleets[1]: expected an "
    assert line + "integer >= 1, got 0\n" in out, out
    assert "Traceback" not in out and "study_config.py" not in out


@needs_snakemake
def test_snakefile_passes_snakemake_lint() -> None:
    assert SNAKEMAKE is not None
    run = subprocess.run(
        [SNAKEMAKE, "-s", str(WORKFLOW / "Snakefile"), "--lint"],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
        cwd=ROOT,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "Lints for" not in run.stdout + run.stderr


# --------------------------------------------------------------------- farms

TINY_FARM = ROOT / "tests" / "farm" / "tiny_farm.yaml"


def test_make_farm_writes_the_shipped_100_turbine_farm(tmp_path: Path) -> None:
    from stlmission.farm.sorties import station_of
    from stlmission.model.farm_parsing import load_farm

    out = tmp_path / "farm100.yaml"
    subprocess.run(
        [sys.executable, str(STUDY / "make_farm.py"), str(out), "--turbines", "100"], check=True
    )
    shipped = ROOT / "missions" / "farms" / "nrel5mw_farm100.yaml"
    assert out.read_bytes() == shipped.read_bytes()
    farm = load_farm(shipped)
    assert (len(farm.turbines), len(farm.stations), len(farm.fleet)) == (100, 10, 40)
    # Each van serves its block of 2 x 5 turbines: its ten are nearest to it.
    served: dict[str, int] = {}
    for t in farm.turbines:
        served[station_of(farm, t)] = served.get(station_of(farm, t), 0) + 1
    assert served == {s.name: 10 for s in farm.stations}


def _farm_config(tmp_path: Path) -> Path:
    path = tmp_path / "farm.yaml"
    path.write_text(
        yaml.safe_dump({"farms": {"tiny": str(TINY_FARM)}, "farm_out": str(tmp_path / "farms")})
    )
    return path


def _farm_snakemake(tmp_path: Path, *args: str) -> subprocess.CompletedProcess[str]:
    assert SNAKEMAKE is not None
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    return subprocess.run(
        [SNAKEMAKE, "-s", str(WORKFLOW / "Snakefile"), "farms", "--configfile",
         str(_farm_config(tmp_path)), "--directory", str(tmp_path), *args],
        capture_output=True, text=True, env=env, timeout=900,
    )  # fmt: skip


def _job_blocks(out: str, rule: str) -> list[str]:
    """The dry run's listing of each job of ``rule`` (or checkpoint)."""
    return [b.split("\n[")[0] for b in re.split(f"(?:rule|checkpoint) {rule}:", out)[1:]]


@needs_snakemake
def test_farm_dry_run_on_the_slurm_profile(tmp_path: Path) -> None:
    """Before the schedule: the schedule (a checkpoint), assemble and validate jobs; once
    it exists, one job per sortie, each with its threads, memory and runtime."""
    slurm = ("--profile", str(WORKFLOW / "profiles" / "slurm"), "--executor", "dryrun")
    args = ("--dry-run", *slurm, "--cores", "8")
    run = _farm_snakemake(tmp_path, *args)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert _jobs(out) == {
        "farm_schedule": 1, "farm_assemble": 1, "farm_validate": 1, "farms": 1, "total": 4
    }  # fmt: skip
    (schedule,) = _job_blocks(out, "farm_schedule")
    assert "threads: 2" in schedule and "runtime=" in schedule and "mem_mb=1500" in schedule
    done = run_cli(
        "farm", str(TINY_FARM), "-o", str(tmp_path / "farms" / "tiny"), "--schedule-only"
    )
    assert done.returncode == 0, done.stderr
    run = _farm_snakemake(tmp_path, *args)
    out = run.stdout + run.stderr
    assert run.returncode == 0, out
    assert _jobs(out) == {
        "farm_sortie": 4, "farm_assemble": 1, "farm_validate": 1, "farms": 1, "total": 7
    }  # fmt: skip
    sorties = _job_blocks(out, "farm_sortie")
    assert len(sorties) == 4
    for block in sorties:
        assert "sorties/" in block and "plan.json" in block
        assert "mem_mb=" in block and "runtime=" in block


@pytest.mark.slow
@needs_snakemake
def test_a_farm_through_the_workflow_end_to_end(tmp_path: Path) -> None:
    """The tiny farm's day as Snakemake jobs (local profile, one core): the farm plan is
    the bytes `stlmission farm` writes, and the validate job's JUnit report has no
    failure (every sortie's artefacts re-checked)."""
    import xml.etree.ElementTree as ET

    run = _farm_snakemake(tmp_path, "--cores", "1")
    assert run.returncode == 0, (run.stdout + run.stderr)[-3000:]
    folder = tmp_path / "farms" / "tiny"
    one = tmp_path / "one"
    done = run_cli("farm", str(TINY_FARM), "-o", str(one), "--no-plots")
    assert done.returncode == 0, done.stderr
    assert (folder / "farm_plan.json").read_bytes() == (one / "farm_plan.json").read_bytes()
    suite = ET.parse(folder / "validate.xml").getroot()
    assert len(list(suite.iter("testcase"))) == 3  # the farm, its schedule, its farm plan
    assert not list(suite.iter("failure")) and not list(suite.iter("error"))
    for name in ("gantt.png", "map.png"):
        assert (folder / "figures" / name).stat().st_size > 0
    again = _farm_snakemake(tmp_path, "--cores", "1", "--dry-run")
    assert "Nothing to be done" in again.stdout + again.stderr
