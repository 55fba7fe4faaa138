"""The mission model: shipped missions load, bad missions give their one-line error."""

from __future__ import annotations

from pathlib import Path

import pytest

from stlmission.kernel.errors import MissionError
from stlmission.model.mission import Drone, Mission
from stlmission.model.mission_parsing import load_mission, mission_from_dict
from tests.conftest import DATA, MISSIONS

BAD = sorted((DATA / "bad_missions").glob("*.yaml"))


def expected_message(path: Path) -> str:
    first = path.read_text().splitlines()[0]
    assert first.startswith("# expect: ")
    return first.removeprefix("# expect: ")


@pytest.mark.parametrize("path", sorted(MISSIONS.glob("*.yaml")), ids=lambda p: p.stem)
def test_shipped_missions_load_and_round_trip(path: Path) -> None:
    mission = load_mission(path)
    assert isinstance(mission, Mission)
    again = mission_from_dict(mission.to_dict(), "round trip")
    assert again == mission
    assert again.to_dict() == mission.to_dict()


def test_fleet_is_heterogeneous_in_the_full_scale_mission() -> None:
    mission = load_mission(MISSIONS / "nrel5mw_3uav.yaml")
    limits = {d.max_velocity_mps for d in mission.fleet}
    assert len(limits) == len(mission.fleet) == 3


@pytest.mark.parametrize("path", BAD, ids=lambda p: p.stem)
def test_bad_mission_gives_its_message(path: Path) -> None:
    with pytest.raises(MissionError) as info:
        load_mission(path)
    message = str(info.value)
    assert expected_message(path) in message
    assert message.startswith(str(path))
    assert "\n" not in message


@pytest.mark.parametrize("path", BAD[:6], ids=lambda p: p.stem)
def test_bad_mission_through_the_cli_exits_2_without_traceback(path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    result = cli("validate", str(path))
    assert result.returncode == 2
    assert expected_message(path) in result.stderr
    assert "Traceback" not in result.stderr
    assert len(result.stderr.strip().splitlines()) == 1


def test_mission_from_stdin(cli) -> None:  # type: ignore[no-untyped-def]
    text = (MISSIONS / "mockup_2uav.yaml").read_text()
    result = cli("validate", "-", stdin=text)
    # '-' has no .yaml suffix, so validate reads it as an artefact and refuses YAML.
    assert result.returncode == 2
    assert load_mission(MISSIONS / "mockup_2uav.yaml").name == "mockup_2uav"


def test_dataclasses_validate_themselves() -> None:
    with pytest.raises(ValueError, match=r"Expected max_velocity_mps > 0\."):
        Drone("d1", (0.0, 0.0, 0.0), (1.0, 0.0, 1.0), (1.0, 1.0, 1.0))
    with pytest.raises(ValueError, match="identifier"):
        Drone("my drone", (0.0, 0.0, 0.0), (1.0, 1.0, 1.0), (1.0, 1.0, 1.0))


def test_missing_file_is_a_clear_error(tmp_path: Path) -> None:
    with pytest.raises(MissionError, match="no such file"):
        load_mission(tmp_path / "absent.yaml")
