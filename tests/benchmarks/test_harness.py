"""The benchmark harness and the benchmark modules' helpers, imported as a package."""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path
from typing import Any

import pytest

from benchmarks import bench, harness
from stlmission.model.mission_parsing import load_mission


def test_timed_returns_the_last_value_and_the_median_wall_time() -> None:
    calls = iter(range(5))
    value, wall = harness.timed(lambda: next(calls), 5)
    assert value == 4 and 0 <= wall < 1
    runs = harness.repeat(lambda: sum(range(10_000)), 3)
    assert [r.value for r in runs] == [sum(range(10_000))] * 3
    assert all(r.wall_s >= 0 and r.cpu_s >= 0 for r in runs)
    with pytest.raises(ValueError, match="runs >= 1"):
        harness.repeat(lambda: 0, 0)


def test_median_and_ratio_leave_out_what_is_unknown() -> None:
    assert harness.median([3.0, None, 1.0, math.nan, 2.0]) == 2.0
    assert harness.median([None]) is None
    assert harness.ratio(3.0, 2.0) == 1.5
    assert math.isnan(harness.ratio(1.0, 0.0)) and math.isnan(harness.ratio(None, 1.0))


def test_run_child_times_a_child_and_keeps_its_exit_code_and_stderr() -> None:
    burn = "import sys; sum(range(3_000_000)); sys.stderr.write('done'); sys.exit(3)"
    done = harness.run_child([sys.executable, "-c", burn], capture_stderr=True)
    assert done.exit_code == 3 and done.stderr == "done"
    assert done.cpu_s > 0 and done.wall_s >= done.cpu_s * 0.5


def test_tables_and_csv(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    harness.print_table("t", [("name", 6), ("value", 7)], [["a     ", harness.fmt(1.5, ".1f", 7)]])
    out = capsys.readouterr().out.splitlines()
    assert out[1:] == ["t", "name     value", "--------------", "a          1.5"]
    assert harness.fmt(None, width=3) == "  -" and harness.pct(0.25, ".0f", 4) == " 25%"
    harness.write_csv(tmp_path / "x.csv", [{"a": 1}, {"b": 2, "a": 3}])
    assert (tmp_path / "x.csv").read_text().splitlines() == ["a,b", "1,", "3,2"]


@pytest.mark.parametrize(("drones", "tasks"), [(2, 10), (4, 40), (8, 100)])
def test_sweep_missions_are_valid(tmp_path: Path, drones: int, tasks: int) -> None:
    path = bench.write_sweep_mission(tmp_path, drones, tasks)
    mission = load_mission(path)
    assert len(mission.fleet) == drones
    assert mission.pylon is not None and mission.blades is not None
    assert len(mission.pylon.targets) + len(mission.blades.scans) == tasks
    # Pylon targets stay on the side away from the hanging blade 1.
    assert all(90 <= t.azimuth_deg <= 270 for t in mission.pylon.targets)
    xs = sorted(d.home_m[0] for d in mission.fleet)
    assert all(d.home_m[1] == -45.0 for d in mission.fleet)
    sep = mission.safety.separation_m
    assert all(b - a >= 2 * sep for a, b in itertools.pairwise(xs))


def test_nlp_size_probe_keeps_the_largest_of_the_refinements_solvers() -> None:
    pytest.importorskip("casadi")
    from stlmission.refinement import RefineSettings
    from stlmission.refinement.nlp import _FixedNLP
    from tests.toy import toy_problem

    nlp = _FixedNLP(toy_problem(), RefineSettings(), None)
    with bench.nlp_size_probe() as sizes:
        nlp._build()
        first = (nlp.model.x.numel(), nlp.model.g.numel())
        a, b = nlp.names
        nlp.add_separation_terms({(a, b, i) for i in range(5)})  # new rows: a new solver
        nlp._build()
    assert sizes["builds"] == 2 == nlp.builds
    assert (sizes["variables"], sizes["rows"]) == (nlp.model.x.numel(), nlp.model.g.numel())
    assert sizes["rows"] == first[1] + 5 and sizes["variables"] == first[0]
    assert sizes["jac_nnz"] > 0 and sizes["hess_nnz"] > 0


def test_stl_semantics_measures_the_plans_certified_formula(mock_plan: Any) -> None:
    from benchmarks import stl_semantics
    from stlmission.maths.stl import robustness
    from stlmission.spec import plan_spec, plan_trace

    _, plan, path = mock_plan
    found = stl_semantics.measure(str(path), 1)
    spec = plan_spec(plan)
    assert found["exact_value"] == robustness(spec.formula, plan_trace(plan), spec.environment)
    assert found["text_value"] == len(spec.formula.to_text())
    assert found["certify_value"] <= found["exact_value"] + 1e-9  # between samples: lower
    assert all(found[name] >= 0 for name in stl_semantics.MEASURES)


@pytest.mark.skipif(not (harness.ROOT / ".git").exists(), reason="needs the git checkout")
def test_a_child_imports_stlmission_from_the_package_of_a_commit(tmp_path: Path) -> None:
    import subprocess

    folder = harness.package_at("HEAD", tmp_path)
    assert (folder / "stlmission" / "__init__.py").is_file()
    command, env = harness.python_with(
        folder, "-c", "import stlmission; print(stlmission.__file__)"
    )
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    assert Path(done.stdout.strip()).is_relative_to(tmp_path)
    command, env = harness.python_with(
        folder, "-c", "import benchmarks; print(benchmarks.__file__)"
    )
    done = subprocess.run(command, env=env, capture_output=True, text=True, check=True)
    assert Path(done.stdout.strip()).parent == harness.ROOT / "benchmarks"
