"""The input-file JSON Schemas: valid, in step with the readers, and with the docs.

A shipped file (mission, scenario, event) that uses a field its schema lacks fails here:
add the field to ``stlmission/kernel/schemas/<kind>.json`` with a title/description, unit and
default, then regenerate the reference with
``stlmission schema <kind> --format markdown > docs/<kind>-reference.md``.
"""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import yaml

from stlmission.kernel.errors import EventError
from stlmission.kernel.schemas import INPUT_SCHEMAS, input_schema, reference_markdown
from stlmission.model.events import event_from_dict
from stlmission.model.mission import SolverSettings, Turbine
from stlmission.model.mission_parsing import mission_from_dict
from stlmission.replanning import ReplanSettings
from stlmission.simulation import scenario_from_dict
from stlmission.simulation.scenario import Tracking, Triggers, Wind

from .conftest import MISSIONS, ROOT

SHIPPED = sorted(
    p
    for folder in ("missions", "scenarios", "examples")
    for p in (ROOT / folder).rglob("*.yaml")
    if "config" not in p.parts
)


def kind_of(data: Any) -> str:
    """Which input file a shipped YAML is, from its top-level keys."""
    if "turbines" in data:
        return "farm"
    if "fleet" in data:
        return "mission"
    if "states" in data or ("time_s" in data and "name" not in data):
        return "event"
    return "scenario"


def schema_errors(kind: str, data: Any) -> list[str]:
    validator = jsonschema.Draft202012Validator(input_schema(kind))
    return [
        f"{'.'.join(map(str, e.absolute_path)) or '(top level)'}: {e.message}"
        for e in validator.iter_errors(data)
    ]


@pytest.mark.parametrize("name", INPUT_SCHEMAS)
def test_schema_is_a_valid_json_schema_with_a_description_per_field(name: str) -> None:
    schema = input_schema(name)
    jsonschema.Draft202012Validator.check_schema(schema)

    def walk(node: Any, path: str) -> None:
        if isinstance(node, dict):
            for key, sub in node.get("properties", {}).items():
                assert "description" in sub or "$ref" in sub, f"{name}: {path}.{key}"
            for key, sub in node.items():
                walk(sub, f"{path}.{key}")
        elif isinstance(node, list):
            for item in node:
                walk(item, path)

    walk(schema, name)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_shipped_file_is_valid_against_its_schema(path: Path) -> None:
    data = yaml.safe_load(path.read_text())
    kind = kind_of(data)
    errors = schema_errors(kind, data)
    assert not errors, (
        f"{path.relative_to(ROOT)} is not valid against stlmission/kernel/schemas/{kind}.json "
        f"(a new field? add it to the schema, then regenerate docs/{kind}-reference.md): "
        + "; ".join(errors)
    )


def test_the_shipped_files_include_every_kind() -> None:
    kinds = {kind_of(yaml.safe_load(p.read_text())) for p in SHIPPED}
    assert {"mission", "scenario", "farm"} <= kinds


@pytest.mark.parametrize("name", INPUT_SCHEMAS)
def test_reference_in_docs_is_generated_from_the_schema(name: str) -> None:
    page = ROOT / "docs" / f"{name}-reference.md"
    assert page.read_text() == reference_markdown(name), (
        f"docs/{name}-reference.md drifted from stlmission/kernel/schemas/{name}.json: run "
        f"stlmission schema {name} --format markdown > docs/{name}-reference.md"
    )


def _defaults(schema: dict[str, Any]) -> dict[str, Any]:
    return {k: v["default"] for k, v in schema["properties"].items() if "default" in v}


def test_mission_schema_defaults_are_the_readers_defaults() -> None:
    """Every default the schema states, written out in a mission, changes nothing."""
    schema = input_schema("mission")
    data = yaml.safe_load((MISSIONS / "mockup_2uav.yaml").read_text())
    plain = mission_from_dict(data, "plain")
    turbine = schema["properties"]["structure"]["properties"]["turbine"]
    solver = schema["properties"]["solver"]
    full = copy.deepcopy(data)
    full["structure"]["turbine"] = {
        k: v for k, v in _defaults(turbine).items() if k not in data["structure"]["turbine"]
    } | data["structure"]["turbine"]
    full["solver"] = _defaults(solver) | data["solver"]
    tasks = schema["properties"]["tasks"]
    full["tasks"] = _defaults(tasks) | data["tasks"]
    full |= {k: v for k, v in _defaults(schema).items() if k not in data}
    assert mission_from_dict(full, "full") == plain
    # And against the dataclasses themselves: every default stated, none invented.
    assert _defaults(turbine) == {
        k: list(v) if isinstance(v, tuple) else v for k, v in Turbine().__dict__.items()
    }
    assert _defaults(solver) == SolverSettings().__dict__


def test_scenario_schema_defaults_are_the_readers_defaults() -> None:
    props = input_schema("scenario")["properties"]
    for key, cls in (
        ("tracking", Tracking),
        ("wind", Wind),
        ("triggers", Triggers),
        ("replan", ReplanSettings),
    ):
        stated = _defaults(props[key])
        actual = {k: list(v) if isinstance(v, tuple) else v for k, v in cls().__dict__.items()}
        assert stated == {k: v for k, v in actual.items() if v is not None}, key
        assert set(props[key]["properties"]) == set(actual), key
    assert scenario_from_dict({"name": "x"}, "s") == scenario_from_dict(
        {"name": "x"} | _defaults(input_schema("scenario")), "s"
    )


def test_event_schema_accepts_what_the_reader_accepts() -> None:
    event = {
        "format_version": "1.0",
        "time_s": 40.0,
        "states": {"uav1": {"position_m": [0, 0, 1], "velocity_mps": [0.1, 0, 0]}},
        "done_tasks": ["pylon_1"],
        "happened": [
            {"type": "lost", "drone": "uav2"},
            {"type": "delay", "drone": "uav1", "duration_s": 10.0},
            {"type": "obstacle", "name": "crane", "min_m": [1, 1, 0], "max_m": [2, 2, 3]},
            {
                "type": "pylon_task",
                "name": "extra",
                "centre_m": [0, 3, 2],
                "half_size_m": 0.25,
                "dwell_s": 3.0,
            },
        ],
    }
    assert schema_errors("event", event) == []
    event_from_dict(event, "e")
    bad = copy.deepcopy(event)
    bad["happened"][1]["duration"] = bad["happened"][1].pop("duration_s")
    assert schema_errors("event", bad)
    with pytest.raises(EventError, match=r"unknown key 'duration' \(did you mean 'duration_s'"):
        event_from_dict(bad, "e")


def test_misspelt_key_is_refused_with_the_closest_known_key(tmp_path: Path, cli) -> None:  # type: ignore[no-untyped-def]
    text = (MISSIONS / "mockup_2uav.yaml").read_text()
    assert "    standoff_m: 1.0\n    dwell_s: 3.0" in text
    bad = tmp_path / "typo.yaml"
    bad.write_text(
        text.replace("    standoff_m: 1.0\n    dwell_s: 3.0", "    standoff: 1.0\n    dwell_s: 3.0")
    )
    result = cli("validate", str(bad))
    assert result.returncode == 2
    assert result.stderr.strip() == (
        f"stlmission: error: {bad}: tasks.pylon: unknown key 'standoff' "
        "(did you mean 'standoff_m'?)"
    )
    assert schema_errors("mission", yaml.safe_load(bad.read_text()))
    # An unknown optional key, with nothing missing, gets the suggestion too.
    extra = tmp_path / "extra.yaml"
    extra.write_text(text.replace("  segment_time_s: 1.0", "  segment_time: 1.0"))
    result = cli("validate", str(extra))
    assert result.returncode == 2
    assert "solver: unknown key 'segment_time' (did you mean 'segment_time_s'?)" in result.stderr


def test_schema_command_prints_each_schema(cli) -> None:  # type: ignore[no-untyped-def]
    for name in INPUT_SCHEMAS:
        result = cli("schema", name)
        assert result.returncode == 0, result.stderr
        assert json.loads(result.stdout) == input_schema(name)
    plan = cli("schema", "plan")
    assert plan.returncode == 0 and json.loads(plan.stdout)["type"] == "object"
    assert cli("schema", "nope").returncode == 2
    assert cli("schema", "mission", "--format", "markdown").stdout == reference_markdown("mission")
