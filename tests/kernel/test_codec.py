"""The artefact codec: fields match the JSON Schemas, errors carry the JSON path,
and a plan with every optional section survives a write and a read."""

from __future__ import annotations

import collections.abc
import dataclasses
import enum
import json
import types
import typing
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Literal

import numpy as np
import pytest

from stlmission.allocation import Allocation
from stlmission.export.certify import ExportReport
from stlmission.fly.flight import ClauseFlight, DroneFlight, FlightResult
from stlmission.kernel._types import FloatArray, Vec3
from stlmission.kernel.artefacts import dumps
from stlmission.kernel.artefacts.codec import (
    FieldCodec,
    JsonCodec,
    decode,
    encode,
    field_hint,
    group_keys,
    json_keys,
    meta,
    omit_none,
)
from stlmission.kernel.errors import ArtefactError
from stlmission.maths.stl import Box, Environment
from stlmission.model.events import (
    DelayedDrone,
    DroneState,
    Event,
    Happening,
    LostDrone,
    NewObstacle,
    NewPylon,
    event_from_dict,
)
from stlmission.model.plan import (
    DronePlan,
    ImpossibleTask,
    Plan,
    ReplanAllocation,
    ReplanAttempt,
    ReplanRoute,
    ReplanSection,
    ReplanWarning,
)
from stlmission.model.scene import Scene
from stlmission.report import Report
from stlmission.simulation import Scenario
from stlmission.simulation.results import (
    SimulationResult,
    SimulationWarning,
    TriggerRecord,
)
from tests.export.plans import mockup_plan

ENVELOPE = {"schema", "schema_version", "provenance"}


def _schema(name: str) -> dict[str, Any]:
    folder = resources.files("stlmission.kernel.artefacts")
    text = folder.joinpath(f"schemas/{name}.json").read_text()
    schema: dict[str, Any] = json.loads(text)
    return schema


def _resolve(node: dict[str, Any], root: dict[str, Any]) -> dict[str, Any]:
    """Follow ``$ref`` and pick the object branch of a ``oneOf [null, object]``."""
    while True:
        if "$ref" in node:
            name = node["$ref"].removeprefix("#/$defs/")
            node = root["$defs"][name]
        elif "oneOf" in node:
            (node,) = [b for b in node["oneOf"] if b.get("type") != "null"]
        else:
            return node


def _nested(hint: Any) -> tuple[str, type] | None:
    """(where the dataclass sits in the schema node, the dataclass) of a field's hint."""
    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType):
        rest = [a for a in args if a is not type(None)]
        return _nested(rest[0]) if len(rest) == 1 else None
    if origin is tuple and len(args) == 2 and args[1] is Ellipsis:
        inner = _nested(args[0])
        return ("items", inner[1]) if inner and not inner[0] else None
    if origin in (dict, collections.abc.Mapping):
        inner = _nested(args[1])
        return ("additionalProperties", inner[1]) if inner and not inner[0] else None
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return ("", hint)
    return None


def _compare(
    cls: type,
    node: dict[str, Any],
    root: dict[str, Any],
    where: str,
    extra: frozenset[str] = frozenset(),
) -> list[str]:
    """Every difference between the codec's keys of ``cls`` and the schema ``node``."""
    node = _resolve(node, root)
    if "properties" not in node:  # an opaque object: nothing to compare
        return []
    props = node["properties"]
    schema_keys = set(props) - (ENVELOPE if where == "$" else set())
    keys = json_keys(cls)
    problems = []
    if schema_keys != set(keys) | extra:
        problems.append(
            f"{where} ({cls.__name__}): schema only {sorted(schema_keys - set(keys) - extra)}, "
            f"code only {sorted((set(keys) | extra) - schema_keys)}"
        )
    for key, spec in keys.items():
        if key not in props:
            continue
        sub = _resolve(props[key], root)
        if spec is None:  # a group (or a derived property, which has no group keys)
            grouped = group_keys(cls, key)
            if grouped and set(grouped) != set(sub.get("properties", {})):
                problems.append(f"{where}.{key}: group keys differ from the schema")
            continue
        problems += _compare_field(cls, spec, sub, root, f"{where}.{key}")
    return problems


def _compare_field(
    cls: type, spec: FieldCodec, sub: dict[str, Any], root: dict[str, Any], where: str
) -> list[str]:
    if spec.encode is not None or spec.decode is not None:
        return []  # a custom layout, compared explicitly below
    nested = _nested(field_hint(cls, spec))
    if nested is None:
        return []
    container, inner = nested
    if getattr(inner, "to_dict", JsonCodec.to_dict) is not JsonCodec.to_dict:
        return []  # written by its own to_dict, not by the codec
    if container:
        if container not in sub or not isinstance(sub[container], dict):
            return [f"{where}: the schema has no {container} for {inner.__name__}"]
        sub = sub[container]
    suffix = {"items": "[]", "additionalProperties": ".*", "": ""}[container]
    return _compare(inner, sub, root, where + suffix)


def _at(root: dict[str, Any], *path: str) -> dict[str, Any]:
    node = root
    for key in path:
        node = _resolve(node, root)[key]
    return node


def _cases() -> list[tuple[str, type, tuple[str, ...], frozenset[str]]]:
    """(schema, class, path of the class's node in the schema, extra schema keys).

    Nested dataclasses are compared through their parent (a report's checks, clauses
    and durations; a simulation's replans; a flight's tracking errors).
    """
    return [
        ("targets-1", Scene, (), frozenset()),
        ("allocation-1", Allocation, (), frozenset()),
        ("plan-1", Plan, (), frozenset()),
        # drones are written by Plan's own hook: each also carries the derived samples.
        ("plan-1", DronePlan, ("properties", "drones", "items"), frozenset({"samples"})),
        ("flight-1", DroneFlight, ("properties", "drones", "items"), frozenset()),
        ("flight-1", ClauseFlight, ("properties", "clauses", "items"), frozenset()),
        ("simulation-1", TriggerRecord, ("properties", "triggers", "items"), frozenset()),
        ("simulation-1", SimulationWarning, ("properties", "warnings", "items"), frozenset()),
        ("simulation-1", ReplanAttempt, ("$defs", "attempt"), frozenset()),
        ("simulation-1", ReplanWarning, ("$defs", "replan_warning"), frozenset()),
        ("simulation-1", Scenario, ("properties", "scenario"), frozenset()),
        ("simulation-1", SimulationResult, (), frozenset()),
        ("flight-1", FlightResult, (), frozenset()),
        ("report-1", Report, (), frozenset()),
        ("export-1", ExportReport, (), frozenset()),
    ]


@pytest.mark.parametrize(
    ("schema", "cls", "path", "extra"),
    _cases(),
    ids=[f"{c[0]}:{c[1].__name__}" for c in _cases()],
)
def test_schema_properties_match_the_codec_fields(
    schema: str, cls: type, path: tuple[str, ...], extra: frozenset[str]
) -> None:
    root = _schema(schema)
    node = _at(root, *path) if path else root
    where = "$" if not path else "$." + ".".join(p for p in path if p != "properties")
    assert _compare(cls, node, root, where, extra) == []


def test_the_comparison_sees_a_drift() -> None:
    """A schema property the code does not write, and a field the schema lacks, both fail."""
    root = _schema("plan-1")
    node = json.loads(json.dumps(_at(root, "properties", "solver")))
    node["properties"]["iterations_total"] = {"type": "integer"}
    del node["properties"]["status"]
    from stlmission.model.plan import SolverStats

    (problem,) = _compare(SolverStats, node, root, "$.solver")
    assert "schema only ['iterations_total']" in problem and "code only ['status']" in problem
    nested = json.loads(json.dumps(root))
    del nested["properties"]["regions"]["properties"]["boxes"]["additionalProperties"][
        "properties"
    ]["max_m"]
    assert any("regions.boxes.*" in p for p in _compare(Plan, nested, nested, "$"))


# ------------------------------------------------------------------ a small example


class Colour(enum.Enum):
    RED = "red"
    BLUE = "blue"


@dataclass(frozen=True)
class Inner:
    kind: Literal["a", "b"]
    at: Vec3 = field(metadata=meta(key="at_m"))


@dataclass(frozen=True)
class Outer:
    name: str
    count: int
    items: tuple[Inner, ...]
    colour: Colour
    table: dict[str, float]
    t: FloatArray = field(metadata=meta(group="samples"))
    note: str | None = field(default=None, metadata=meta(omit_if=omit_none))
    cache: int = field(default=0, metadata=meta(skip=True))

    __json_derived__ = ("size",)

    @property
    def size(self) -> int:
        return len(self.items)


def _outer() -> Outer:
    return Outer(
        "x", 2, (Inner("a", (1.0, 2.0, 3.0)),), Colour.BLUE, {"k": 1.5}, np.array([0.0, 0.5])
    )


def test_encode_follows_the_metadata_and_decode_inverts_it() -> None:
    data = json.loads(dumps(encode(_outer())))
    assert data == {
        "name": "x",
        "count": 2,
        "items": [{"kind": "a", "at_m": [1.0, 2.0, 3.0]}],
        "colour": "blue",
        "table": {"k": 1.5},
        "samples": {"t": [0.0, 0.5]},
        "size": 1,
    }
    back = decode(Outer, data)
    assert back.items == (Inner("a", (1.0, 2.0, 3.0)),) and back.colour is Colour.BLUE
    assert back.note is None and back.cache == 0
    np.testing.assert_array_equal(back.t, [0.0, 0.5])
    assert encode(back)["samples"]["t"].tolist() == [0.0, 0.5]


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda d: d.pop("count"), "src: $: 'count' is a required property"),
        (lambda d: d.update(count=1.5), "src: $.count: 1.5 is not of type 'integer'"),
        (lambda d: d.update(count=True), "src: $.count: True is not of type 'integer'"),
        (
            lambda d: d["items"][0].update(at_m=[1, "y", 3]),
            "src: $.items[0].at_m[1]: 'y' is not of type 'number'",
        ),
        (lambda d: d["items"][0].update(at_m=[1, 2]), "src: $.items[0].at_m: expected 3 items"),
        (lambda d: d["items"][0].update(kind="c"), "src: $.items[0].kind: 'c' is not one of"),
        (lambda d: d.update(colour="green"), "src: $.colour: 'green' is not one of"),
        (lambda d: d.update(table=[]), "src: $.table: [] is not of type 'object'"),
        (lambda d: d["table"].update(k=None), "src: $.table.k: None is not of type 'number'"),
        (lambda d: d.pop("samples"), "src: $.samples: 't' is a required property"),
        (lambda d: d["samples"].update(t=[[1], 2]), "src: $.samples.t: expected a rectangular"),
        (lambda d: d.update(items={}), "src: $.items: {} is not of type 'array'"),
    ],
)
def test_decode_errors_carry_the_json_path(mutate: Any, message: str) -> None:
    data = json.loads(dumps(encode(_outer())))
    mutate(data)
    with pytest.raises(ArtefactError) as caught:
        decode(Outer, data, source="src")
    assert str(caught.value).startswith(message)


def test_a_value_the_class_refuses_is_an_artefact_error_at_its_path() -> None:
    regions = encode(Environment({"b": Box((0.0, 0.0, 0.0), (1.0, 1.0, 1.0))}))
    regions["boxes"]["b"]["min_m"] = [2.0, 0.0, 0.0]
    with pytest.raises(ArtefactError, match=r"^plan: \$\.regions\.boxes\.b: box lower corner"):
        decode(Environment, regions, "$.regions", source="plan")


# ----------------------------------------------------------------- the plan, in full


def _replan_section(with_policy: bool) -> ReplanSection:
    warning = ReplanWarning(3.0, 0.01, 0.05, "sep", None, 0.01, 0.04, True)
    return ReplanSection(
        start_time_s=3.0,
        event={"format_version": 1, "time_s": 3.0, "states": {}, "done_tasks": []},
        done_tasks=("pylon_1",),
        lost_drones=("uav2",),
        remaining_tasks=("scan_1",),
        impossible_tasks=(ImpossibleTask("scan_2", "too far"),),
        stretch_factor=1.15,
        allocation=ReplanAllocation("pyvrp", (ReplanRoute("uav1", 4.0, ("scan_1",), 20.0),)),
        attempts=(ReplanAttempt("as set", 0.01, 0.5), ReplanAttempt("again", None, 0.2, "x"))
        if with_policy
        else None,
        warning=warning if with_policy else None,
    )


@pytest.mark.parametrize("with_policy", [False, True])
def test_a_replanned_plan_round_trips_through_json(with_policy: bool) -> None:
    plan = dataclasses.replace(mockup_plan(), replan=_replan_section(with_policy))
    data = json.loads(dumps(plan.to_dict()))
    section = data["replan"]
    assert ("attempts" in section) is with_policy and ("warning" in section) is with_policy
    if with_policy:
        assert section["attempts"][1] == {"label": "again", "robustness": None, "error": "x"}
        assert section["warning"]["message"].startswith("WARNING: the replan from t = 3 s")
    back = Plan.from_dict(data, "plan")
    assert back.replan == plan.replan
    assert isinstance(back.regions, Environment)
    again = json.loads(dumps(back.to_dict()))
    for d in (again, data):  # samples are re-derived from the rounded waypoints
        for drone in d["drones"]:
            drone.pop("samples")
    assert again == data
    assert "replan" not in mockup_plan().to_dict()


def test_arrays_decode_through_a_pep_695_alias_as_numpy_2_5_writes_ndarray() -> None:
    """numpy >= 2.5 defines ``NDArray`` as a ``TypeAliasType``, so a hint's origin is the
    alias, not ``ndarray`` (the Python 3.13 lock has numpy 2.5; 3.11's has 2.4)."""
    import numpy as np

    from stlmission.kernel.artefacts.codec import _decode

    class Alias:  # what typing.TypeAliasType offers the codec: a name and a __value__
        __name__ = "NDArray"
        __value__ = np.ndarray[tuple[Any, ...], np.dtype[np.float64]]

    hint = types.GenericAlias(Alias, (np.float64,))
    assert typing.get_origin(hint) is Alias
    values = _decode(hint, [[1.0, 2.0], [3.0, 4.0]], "$.p", "<test>")
    np.testing.assert_array_equal(values, [[1.0, 2.0], [3.0, 4.0]])


# ------------------------------------------------ tags, inline fields, grouped derived


@dataclass(frozen=True)
class Knob:
    low: float
    high: float


@dataclass(frozen=True)
class Panel:
    name: str
    knob: Knob = field(metadata=meta(inline=True))
    level: float = field(metadata=meta(group="state"))

    __json_derived__ = ("state.ok",)

    @property
    def ok(self) -> bool:
        return self.knob.low <= self.level <= self.knob.high


def test_inline_fields_and_derived_properties_in_a_group() -> None:
    panel = Panel("p", Knob(0.0, 1.0), 0.5)
    data = encode(panel)
    assert data == {"name": "p", "low": 0.0, "high": 1.0, "state": {"level": 0.5, "ok": True}}
    assert decode(Panel, data) == panel
    assert set(json_keys(Panel)) == {"name", "low", "high", "state"}
    assert set(group_keys(Panel, "state")) == {"level", "ok"}
    with pytest.raises(ArtefactError, match=r"^src: \$: 'high' is a required property"):
        decode(Panel, {"name": "p", "low": 0.0, "state": {"level": 0.5}}, source="src")


def _event() -> Event:
    happened: tuple[Happening, ...] = (
        LostDrone("uav2"),
        DelayedDrone("uav1", 2.5),
        NewObstacle("crane", (0.0, 0.0, 0.0), (1.0, 1.0, 2.0)),
        NewPylon("extra", (1.0, 2.0, 3.0), 0.25, 3.0),
    )
    states = {"uav1": DroneState((1.0, 2.0, 3.0), (0.1, 0.0, 0.0))}
    return Event(40.0, states, ("pylon_1",), happened)


def test_an_event_is_written_with_tags_and_read_back_by_the_codec_and_the_parser() -> None:
    """The codec's layout is the event file's: the YAML parser reads what the codec
    writes, and the codec picks each happening by its ``type``."""
    event = _event()
    data = json.loads(dumps(event.to_dict()))
    assert data["format_version"] == "1.0"
    assert data["happened"][2] == {
        "type": "obstacle",
        "name": "crane",
        "min_m": [0.0, 0.0, 0.0],
        "max_m": [1.0, 1.0, 2.0],
    }
    assert [h["type"] for h in data["happened"]] == ["lost", "delay", "obstacle", "pylon_task"]
    assert Event.from_dict(data) == event
    assert event_from_dict(data, "<event>") == event


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda h: h.update(type="crash"), "ev: $.happened[0].type: 'crash' is not one of"),
        (lambda h: h.pop("type"), "ev: $.happened[0]: 'type' is a required property"),
        (lambda h: h.pop("drone"), "ev: $.happened[0]: 'drone' is a required property"),
    ],
)
def test_a_tagged_union_names_the_bad_tag(mutate: Any, message: str) -> None:
    data = json.loads(dumps(_event().to_dict()))
    mutate(data["happened"][0])
    with pytest.raises(ArtefactError) as caught:
        decode(Event, data, source="ev")
    assert str(caught.value).startswith(message)


def test_a_tagged_class_read_alone_checks_its_tag() -> None:
    with pytest.raises(ArtefactError, match=r"^ev: \$\.type: 'delay' is not one of \['lost'\]"):
        decode(LostDrone, {"type": "delay", "drone": "uav1"}, source="ev")


def test_every_shipped_scenario_round_trips_with_its_tagged_inline_events() -> None:
    """A scenario's events carry the happening's keys beside ``time_s`` (``inline``),
    and reading picks the happening by its ``type``."""
    from pathlib import Path

    from stlmission.simulation import load_scenario

    root = Path(__file__).resolve().parents[2] / "scenarios"
    files = sorted(root.rglob("*.yaml"))
    assert files
    for path in files:
        scenario = load_scenario(path)
        data = json.loads(dumps(scenario.to_dict()))
        for event in data["events"]:
            assert "time_s" in event and "type" in event and "what" not in event
        assert Scenario.from_dict(data, str(path)) == scenario
