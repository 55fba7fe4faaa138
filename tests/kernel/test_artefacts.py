"""The artefact layer: deterministic bytes, atomic writes, versions and validation paths."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlmission.kernel.artefacts import (
    canonical_sha256,
    dumps,
    load_document,
    make_document,
    make_provenance,
    parse_document,
    write_text_atomic,
)
from stlmission.kernel.artefacts.io import round_float
from stlmission.kernel.errors import ArtefactError, InputError

json_values = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(-(10**9), 10**9)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=5), children, max_size=4)
    ),
    max_leaves=20,
)


@given(json_values)
def test_dumps_is_a_fixed_point_after_one_rounding(value: object) -> None:
    text = dumps(value)
    assert dumps(json.loads(text)) == text


@given(st.floats(allow_nan=False, allow_infinity=False))
def test_rounding_error_is_below_the_documented_precision(x: float) -> None:
    r = round_float(x)
    assert math.isclose(r, x, rel_tol=1e-10, abs_tol=0.0) or abs(x) < 1e-300


def test_canonical_hash_ignores_key_order_and_layout() -> None:
    assert canonical_sha256({"a": 1, "b": [1.0, 2]}) == canonical_sha256({"b": [1.0, 2], "a": 1})
    assert canonical_sha256({"a": 1}) != canonical_sha256({"a": 2})


def test_nan_is_refused_on_write() -> None:
    with pytest.raises(ValueError, match="finite"):
        dumps({"x": float("nan")})


def _simulation_like() -> dict[str, object]:
    # The envelope alone is enough for these tests; the kind's body schema is checked in
    # each stage's own tests.
    return make_document("targets", {}, make_provenance("test", {"mission": {"a": 1}}))


def test_unknown_major_version_is_refused(tmp_path: Path) -> None:
    doc = _simulation_like()
    doc["schema_version"] = "9.0"
    path = tmp_path / "future.json"
    path.write_text(json.dumps(doc))
    with pytest.raises(
        ArtefactError, match=r"\$.schema_version: targets version 9.0 is not supported"
    ):
        load_document(path)


def test_unknown_kind_and_wrong_kind_are_refused() -> None:
    doc = _simulation_like()
    with pytest.raises(ArtefactError, match=r"expected stlmission/plan, got stlmission/targets"):
        parse_document(doc, "x.json", expected_kind="plan")
    doc["schema"] = "stlmission/banana"
    with pytest.raises(ArtefactError, match="unknown artefact kind"):
        parse_document(doc, "x.json")


def test_envelope_errors_carry_the_json_path() -> None:
    doc = _simulation_like()
    doc["provenance"]["inputs"]["mission"] = "not-a-hash"  # type: ignore[index]
    with pytest.raises(ArtefactError, match=r"x.json: \$.provenance.inputs.mission: "):
        parse_document(doc, "x.json")


def test_invalid_json_and_nan_in_files(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text('{"schema": ')
    with pytest.raises(ArtefactError, match=r"bad\.json:1:12: invalid JSON"):
        load_document(bad)
    bad.write_text('{"x": NaN}')
    with pytest.raises(ArtefactError, match="NaN is not allowed"):
        load_document(bad)


def test_atomic_write_leaves_no_partial_file(tmp_path: Path) -> None:
    target = tmp_path / "a.json"
    target.write_text("old")

    write_text_atomic("new", target)
    assert target.read_text() == "new"
    with pytest.raises(TypeError):
        write_text_atomic(None, target)  # type: ignore[arg-type]
    assert target.read_text() == "new"
    assert [p.name for p in tmp_path.iterdir()] == ["a.json"]


def test_write_into_missing_folder_is_an_input_error(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="does not exist"):
        write_text_atomic("x", tmp_path / "nope" / "a.json")


def test_provenance_records_the_numeric_library_versions() -> None:
    """Any library that can change an artefact's numbers is named with its version."""
    import platform
    from importlib import metadata

    from stlmission.kernel.artefacts.documents import make_provenance

    libraries = make_provenance("targets")["libraries"]
    assert libraries["python"] == platform.python_version()
    for name in ("numpy", "scipy", "trimesh", "casadi", "highspy", "cvxpy", "pyvrp"):
        assert libraries[name] == metadata.version(name)
