"""The cached artefact validator with its fast ``items`` path: the same verdicts and
errors as a plain Draft 2020-12 validator; the documents ``run`` writes are encoded once."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from stlmission.kernel.artefacts import documents, dumps, validated_document
from stlmission.kernel.artefacts.io import canonical_sha256
from stlmission.kernel.errors import ArtefactError
from tests.conftest import MISSIONS


@pytest.fixture(scope="module")
def mockup_docs() -> dict[str, dict[str, Any]]:
    """The mock-up's targets and allocation artefacts (made in process)."""
    from stlmission.application.stages import allocate_stage, targets_stage
    from stlmission.model.mission_parsing import load_mission

    scene, targets = targets_stage(load_mission(MISSIONS / "mockup_2uav.yaml"))
    _, allocation = allocate_stage(scene, targets)
    return {"targets": targets.data, "allocation": allocation.data}


def _plain_errors(instance: Any, schema_name: str) -> list[tuple[list[Any], str]]:
    validator = jsonschema.Draft202012Validator(documents._schema(schema_name))
    errors = sorted(validator.iter_errors(instance), key=lambda e: list(e.absolute_path))
    return [(list(e.absolute_path), e.message) for e in errors]


def _fast_errors(instance: Any, schema_name: str) -> list[tuple[list[Any], str]]:
    validator = documents._validator(schema_name)
    errors = sorted(validator.iter_errors(instance), key=lambda e: list(e.absolute_path))
    return [(list(e.absolute_path), e.message) for e in errors]


def _mutations(kind: str) -> list[tuple[list[Any], Any]]:
    """(JSON path, new value) pairs that break the document in the arrays of numbers."""
    if kind == "targets":
        return [
            (["obstacles", 0, "min_m"], [0.0, 1.0]),
            (["obstacles", 0, "max_m", 1], "high"),
            (["obstacles", 0, "max_m", 2], True),
        ]
    guess = ["initial_guess", 0, "waypoints"]
    return [
        ([*guess, "positions", 3], [1.0, 2.0]),
        ([*guess, "positions", 4, 1], "x"),
        ([*guess, "velocities", 2, 0], None),
        ([*guess, "velocities", 5], [1.0, 2.0, 3.0, 4.0]),
        ([*guess, "positions", 1, 2], False),
        ([*guess, "segment_time_s"], -1.0),
    ]


def _set(data: dict[str, Any], path: list[Any], value: Any) -> None:
    node: Any = data
    for part in path[:-1]:
        node = node[part]
    node[path[-1]] = value


@pytest.mark.parametrize("kind", ["targets", "allocation"])
def test_fast_validator_gives_jsonschemas_errors(
    mockup_docs: dict[str, dict[str, Any]], kind: str
) -> None:
    good = mockup_docs[kind]
    assert _fast_errors(good, f"{kind}-1") == _plain_errors(good, f"{kind}-1") == []
    for path, value in _mutations(kind):
        bad = copy.deepcopy(good)
        _set(bad, path, value)
        plain = _plain_errors(bad, f"{kind}-1")
        assert plain, path  # the mutation does break the document
        assert _fast_errors(bad, f"{kind}-1") == plain
    bad = copy.deepcopy(good)
    for path, value in _mutations(kind):  # several errors at once: the same sorted list
        _set(bad, path, value)
    assert _fast_errors(bad, f"{kind}-1") == _plain_errors(bad, f"{kind}-1")


def test_bad_number_in_a_row_is_reported_with_its_path(
    mockup_docs: dict[str, dict[str, Any]],
) -> None:
    bad = copy.deepcopy(mockup_docs["allocation"])
    bad["initial_guess"][0]["waypoints"]["positions"][4][1] = "x"
    with pytest.raises(ArtefactError, match=r"initial_guess\[0\]\.waypoints\.positions\[4\]\[1\]"):
        documents.parse_document(bad, "allocation.json")


@pytest.mark.parametrize(
    "schema",
    [
        {"type": "array", "items": {"type": "number", "minimum": 0}, "maxItems": 2},
        {"type": "array", "items": {"type": "number", "exclusiveMinimum": 0}},
        {"type": "array", "items": {"type": "string"}, "minItems": 1},
        {"type": "array", "items": {"type": "boolean"}},
        {"type": "array", "items": {"$ref": "#/$defs/v"}, "$defs": {}},
    ],
)
@pytest.mark.parametrize(
    "instance", [[], [0], [0.5, 2], [-1.0], [0.0], ["a"], [True], [1, "a", None], [[1, 2, 3]]]
)
def test_compiled_predicates_never_accept_an_invalid_array(
    schema: dict[str, Any], instance: list[Any]
) -> None:
    root = {"$defs": {"v": {"type": "array", "items": {"type": "number"}, "maxItems": 3}}}
    check = documents._compile(schema, root, {})
    if check is None:  # a $ref to a missing def: not compiled
        return
    full = {**schema, "$defs": root["$defs"]}
    valid = jsonschema.Draft202012Validator(full).is_valid(instance)
    assert check(instance) <= valid  # True only for valid instances (never a wrong pass)
    if all(type(x) in (int, float) for x in instance) and "string" not in str(schema):
        assert check(instance) == valid


def test_unsupported_keywords_are_not_compiled() -> None:
    for schema in (
        {"type": "object"},
        {"type": "array", "items": {"type": "integer"}},
        {"type": "number", "maximum": 3},
        {"enum": [1, 2]},
        {"type": "array", "items": {"type": "number"}, "uniqueItems": True},
    ):
        assert documents._compile(schema, {}, {}) is None


def test_validated_document_keeps_its_text_and_hash(
    mockup_docs: dict[str, dict[str, Any]], tmp_path: Path
) -> None:
    from stlmission.application.stages import save_document

    data = mockup_docs["allocation"]
    body = {k: v for k, v in data.items() if k not in ("schema", "schema_version", "provenance")}
    provenance = copy.deepcopy(data["provenance"])
    provenance["inputs"].pop("scene")
    doc = validated_document("allocation", body, provenance)
    assert doc.text == dumps(doc.data)
    assert json.loads(doc.text) == doc.data
    expected = canonical_sha256({k: v for k, v in doc.data.items() if k != "timings"})
    assert doc.sha256 == expected
    save_document(doc, tmp_path / "a.json")
    assert (tmp_path / "a.json").read_text() == doc.text
    read = documents.load_document(tmp_path / "a.json")
    assert read.text is None and read.sha256 == doc.sha256 and read.data == doc.data
