"""``stlmission targets`` and ``stlmission mesh`` end to end, through the installed CLI."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml

from stlmission.kernel.artefacts import dumps, load_document, make_document
from stlmission.model.scene import Scene
from tests.conftest import MISSIONS


@pytest.mark.parametrize("name", ["mockup_2uav", "nrel5mw_3uav"])
def test_targets_then_validate(cli, tmp_path: Path, name: str) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "targets.json"
    result = cli("targets", str(MISSIONS / f"{name}.yaml"), "-o", str(out))
    assert result.returncode == 0, result.stderr
    assert result.stdout == ""
    assert "pylon targets" in result.stderr and "obstacle boxes" in result.stderr
    check = cli("validate", str(out))
    assert check.returncode == 0, check.stderr
    doc = load_document(out, "targets")
    assert doc.provenance["command"] == "targets"
    assert set(doc.provenance["inputs"]) == {"mission"}
    assert "trimesh" in doc.provenance["solvers"]


def test_round_trip_gives_equal_scene_and_identical_bytes(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    out = tmp_path / "targets.json"
    assert cli("targets", str(MISSIONS / "mockup_2uav.yaml"), "-o", str(out)).returncode == 0
    doc = load_document(out, "targets")
    scene = Scene.from_dict(doc.data)
    again = make_document("targets", scene.to_dict(), doc.provenance)
    assert dumps(again) == out.read_text()
    assert Scene.from_dict(json.loads(dumps(again))) == scene


def test_stdin_to_stdout_is_deterministic(cli) -> None:  # type: ignore[no-untyped-def]
    text = (MISSIONS / "mockup_2uav.yaml").read_text()
    first = cli("targets", "-", "-o", "-", stdin=text)
    second = cli("targets", "-", stdin=text)
    assert first.returncode == 0, first.stderr
    assert first.stdout == second.stdout
    assert json.loads(first.stdout)["schema"] == "stlmission/targets"


def test_mesh_then_targets_from_the_mesh(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    glb = tmp_path / "turbine.glb"
    result = cli("mesh", str(MISSIONS / "mockup_2uav.yaml"), "-o", str(glb))
    assert result.returncode == 0, result.stderr
    assert "blade_3" in result.stderr
    data = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    data["structure"] = {"mesh": {"path": "turbine.glb"}}
    mission = tmp_path / "mesh_mission.yaml"
    mission.write_text(yaml.safe_dump(data))
    out = tmp_path / "targets.json"
    result = cli("targets", str(mission), "-o", str(out))
    assert result.returncode == 0, result.stderr
    structure = load_document(out, "targets").data["structure"]
    assert structure["kind"] == "mesh" and structure["path"] == "turbine.glb"
    assert len(structure["sha256"]) == 64


def _write(tmp_path: Path, data: dict) -> Path:  # type: ignore[type-arg]
    path = tmp_path / "mission.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


@pytest.mark.parametrize(
    ("change", "code", "message"),
    [
        ({"structure": {"mesh": {"path": "absent.stl"}}}, 2, "absent.stl: no such file"),
        ({"tasks.blades.dwell_s": 1.0}, 2, "tasks.blades.dwell_s"),
        ({"tasks.pylon.standoff_m": 0.4}, 2, "tasks.pylon.standoff_m"),
        ({"tasks.blades.scans": [{"blade": 1, "side": "suction"}]}, 3, "blade1_suction"),
    ],
)
def test_errors_are_one_line_with_exit_code_and_no_output(  # type: ignore[no-untyped-def]
    cli,
    tmp_path: Path,
    change: dict,
    code: int,
    message: str,  # type: ignore[type-arg]
) -> None:
    data = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    for key, value in change.items():
        node = data
        *path, last = key.split(".")
        for part in path:
            node = node[part]
        node[last] = value
    if "suction" in message:  # the mock-up's suction sides face the tower: use the NREL one
        data = yaml.safe_load((MISSIONS / "nrel5mw_3uav.yaml").read_text())
        data["tasks"]["blades"]["scans"] = change["tasks.blades.scans"]
    out = tmp_path / "targets.json"
    result = cli("targets", str(_write(tmp_path, data)), "-o", str(out))
    assert result.returncode == code, result.stderr
    assert result.stderr.startswith("stlmission: error: ")
    assert message in result.stderr
    assert result.stderr.count("\n") == 1
    assert "Traceback" not in result.stderr
    assert not out.exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".targets")]


def test_mesh_command_refuses_an_unknown_suffix(cli, tmp_path: Path) -> None:  # type: ignore[no-untyped-def]
    result = cli("mesh", str(MISSIONS / "mockup_2uav.yaml"), "-o", str(tmp_path / "t.xyz"))
    assert result.returncode == 2
    assert "cannot tell the mesh format" in result.stderr
    assert not list(tmp_path.iterdir())
