"""The public Python API: the example of docs/api.md runs, every exported name resolves, and
``import stlmission`` imports none of the heavy libraries."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import stlmission
from stlmission.kernel.errors import StlMissionError

from .conftest import MISSIONS

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("casadi", "cvxpy", "trimesh", "matplotlib")


def _python(code: str, cwd: Path, timeout: float) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONPATH=str(ROOT))
    return subprocess.run(
        [sys.executable, "-c", code],
        cwd=cwd,
        env=env,
        capture_output=True,
        text=True,
        timeout=timeout,
        check=False,
    )


def readme_example() -> str:
    """The first ``python`` code block of docs/api.md."""
    text = (ROOT / "docs" / "api.md").read_text()
    match = re.search(r"```python\n(.*?)```", text, re.S)
    assert match is not None, "docs/api.md has no python code block"
    return match.group(1)


def test_the_api_example_runs_on_the_mockup_mission(tmp_path: Path) -> None:
    code = readme_example()
    assert len(code.strip().splitlines()) <= 12
    (tmp_path / "missions").symlink_to(MISSIONS)
    result = _python(code, tmp_path, timeout=600)
    assert result.returncode == 0, result.stderr
    assert result.stdout.startswith("plan satisfied and within margin: robustness")
    assert "report satisfied and within margin" in result.stdout
    written = sorted(p.name for p in (tmp_path / "out" / "csv").iterdir())
    # the trajectories, the camera's photos and the certificate
    assert written == [
        "export-report.json", "uav1.csv", "uav1.photos.csv", "uav2.csv", "uav2.photos.csv",
    ]  # fmt: skip


def test_import_stlmission_loads_no_heavy_library(tmp_path: Path) -> None:
    code = "import json, sys, stlmission; print(json.dumps(sorted(sys.modules)))"
    result = _python(code, tmp_path, timeout=120)
    assert result.returncode == 0, result.stderr
    loaded = {name.split(".")[0] for name in json.loads(result.stdout)}
    assert not loaded & set(HEAVY)
    assert "stlmission.refinement" not in json.loads(result.stdout)


def test_every_exported_name_resolves() -> None:
    exported = set(stlmission.__all__) - {"__version__"}
    assert exported == set(stlmission._EXPORTS)
    for name in sorted(exported):
        value = getattr(stlmission, name)
        assert value.__module__.startswith("stlmission"), name
        if name.endswith("Error") or name == "EnvironmentFailure":
            assert issubclass(value, StlMissionError), name
    for name in ("load_mission", "extract_scene", "allocate", "refine", "make_report"):
        assert callable(getattr(stlmission, name)) and getattr(stlmission, name).__doc__


def test_stage_functions_and_their_packages_have_different_names() -> None:
    """``stlmission.refine`` is the API function and ``stlmission.refinement`` the package,
    so importing a submodule can never rebind the function (nor the function hide the
    package from ``import stlmission.refinement.nlp as m`` or ``mock.patch``)."""
    import importlib

    import stlmission.refinement.nlp as nlp
    import stlmission.replanning.warm
    import stlmission.simulation.plant

    assert nlp is importlib.import_module("stlmission.refinement.nlp")
    assert stlmission.refine.__module__ == "stlmission.application.api"
    assert stlmission.replan.__module__.startswith("stlmission.replanning")
    assert stlmission.simulate.__module__.startswith("stlmission.simulation")
    assert stlmission.refinement.RefineSettings is stlmission.RefineSettings
