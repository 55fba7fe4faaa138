"""Artefact documents: kinds, schema versions, validation and provenance.

A document's body is validated against the JSON Schema of its kind and *major*
version; a document from a newer minor version of the same major is accepted (minor
versions only add optional fields), an unknown major version is refused.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from functools import cache, cached_property
from importlib import resources
from pathlib import Path
from typing import Any

from stlmission.kernel._version import __version__
from stlmission.kernel.artefacts.io import canonical_sha256, dumps, read_json, write_text_atomic
from stlmission.kernel.errors import ArtefactError

#: The current schema version written for each artefact kind.
SCHEMA_VERSIONS: dict[str, str] = {
    "targets": "1.3",
    "allocation": "1.2",
    "plan": "1.7",
    "report": "1.3",
    "simulation": "1.4",
    "flight": "1.2",
    "margin": "1.1",
    "export": "1.1",
    "farm_plan": "1.0",
    "farm_schedule": "1.0",
}
KINDS = tuple(SCHEMA_VERSIONS)
_PREFIX = "stlmission/"


@dataclass(frozen=True)
class Document:
    """A validated artefact: its kind, schema version, provenance and whole JSON object.

    ``text`` is the artefact's JSON text when the Document was made from it by
    :func:`validated_document` (what :func:`stlmission.application.stages.save_document` writes, so
    the document is not encoded twice); ``None`` for a document read from a file.
    """

    kind: str
    schema_version: str
    provenance: dict[str, Any]
    data: dict[str, Any] = field(repr=False)
    text: str | None = field(default=None, repr=False, compare=False)

    @cached_property
    def sha256(self) -> str:
        """Canonical hash of the document as recorded by its successors.

        The top-level ``timings`` (wall-clock times, the only non-deterministic field)
        are left out, so that re-running a stage gives its successors the same input
        hash and the whole chain stays byte-identical. Computed once (the data of a
        Document is never changed); a Document made from its own text is already
        normalised.
        """
        body = {k: v for k, v in self.data.items() if k != "timings"}
        return canonical_sha256(body, normalised=self.text is not None)


@cache
def _schema(name: str) -> dict[str, Any]:
    text = (
        resources.files("stlmission.kernel.artefacts").joinpath(f"schemas/{name}.json").read_text()
    )
    schema: dict[str, Any] = json.loads(text)
    return schema


def artefact_schema(kind: str) -> dict[str, Any]:
    """The JSON Schema of the current major version of artefact ``kind``."""
    return _schema(f"{kind}-{SCHEMA_VERSIONS[kind].split('.')[0]}")


def _json_path(parts: Any) -> str:
    path = "$"
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


Check = Callable[[Any], bool]


def _compile(schema: Any, root: dict[str, Any], checks: dict[int, Check | None]) -> Check | None:
    """A fast predicate that is true only for instances valid against ``schema``, or
    ``None`` when ``schema`` uses more than the few keywords of number arrays (``type``
    number/string/boolean/array, ``items``, ``minItems``, ``maxItems``, ``minimum``,
    ``exclusiveMinimum``, and a local ``$ref`` to them).

    Every compiled sub-schema is recorded in ``checks`` under its ``id``.
    """
    key = id(schema)
    if key in checks:
        return checks[key]
    checks[key] = None  # a recursive $ref compiles to None
    check = _compile_one(schema, root, checks)
    checks[key] = check
    return check


def _compile_one(
    schema: Any, root: dict[str, Any], checks: dict[int, Check | None]
) -> Check | None:
    if not isinstance(schema, dict):
        return None
    allowed = {"type", "items", "minItems", "maxItems", "minimum", "exclusiveMinimum", "$ref"}
    if set(schema) - allowed - {"title", "description", "$comment"}:
        return None
    if "$ref" in schema:
        ref = schema["$ref"]
        if len(schema) > 1 or not isinstance(ref, str) or not ref.startswith("#/$defs/"):
            return None
        target = root.get("$defs", {}).get(ref[len("#/$defs/") :])
        return None if target is None else _compile(target, root, checks)
    kind = schema.get("type")
    if kind == "array":
        if {"minimum", "exclusiveMinimum"} & set(schema):
            return None
        item = _compile(schema["items"], root, checks) if "items" in schema else None
        if "items" in schema and item is None:
            return None
        lo = schema.get("minItems", 0)
        hi = schema.get("maxItems", float("inf"))

        def array(x: Any) -> bool:
            return (
                type(x) is list and lo <= len(x) <= hi and (item is None or all(item(v) for v in x))
            )

        return array
    if {"items", "minItems", "maxItems"} & set(schema):
        return None
    if kind == "number":
        low = schema.get("minimum", float("-inf"))
        above = schema.get("exclusiveMinimum")

        def number(x: Any) -> bool:
            t = type(x)
            return (t is float or t is int) and x >= low and (above is None or x > above)

        return number
    if set(schema) - {"type", "title", "description", "$comment"}:
        return None
    if kind == "string":
        return lambda x: type(x) is str
    if kind == "boolean":
        return lambda x: type(x) is bool
    return None


@cache
def _validator(schema_name: str) -> Any:
    """The Draft 2020-12 validator of ``schema_name``, built once.

    Its ``items`` keyword first tries the compiled predicate of its sub-schema
    (:func:`_compile`): the arrays of numbers that make up most of an artefact (samples,
    waypoints) are then checked in one pass instead of one validator call per number. A
    failing predicate falls back to jsonschema's own ``items``, so the errors (and their
    messages) are exactly jsonschema's.
    """
    import jsonschema

    base = jsonschema.Draft202012Validator
    schema = _schema(schema_name)
    checks: dict[int, Check | None] = {}
    plain_items = base.VALIDATORS["items"]

    def items(validator: Any, sub: Any, instance: Any, parent: dict[str, Any]) -> Iterator[Any]:
        check = checks.get(id(sub)) if "prefixItems" not in parent else None
        if check is None and id(sub) not in checks:
            check = _compile(sub, schema, checks)
        if check is not None and type(instance) is list and all(check(v) for v in instance):
            return
        yield from plain_items(validator, sub, instance, parent)

    cls = jsonschema.validators.extend(base, {"items": items})
    return cls(schema)


def _validate(instance: Any, schema_name: str, source: str) -> None:
    validator = _validator(schema_name)
    errors = sorted(validator.iter_errors(instance), key=lambda e: list(e.absolute_path))
    if errors:
        first = errors[0]
        message = first.message if len(first.message) < 200 else first.message[:200] + "..."
        raise ArtefactError(f"{source}: {_json_path(first.absolute_path)}: {message}")


def parse_document(
    data: Any,
    source: str,
    expected_kind: str | None = None,
    *,
    text: str | None = None,
    check_embedded: bool = True,
) -> Document:
    """Validate the JSON object ``data`` read from ``source`` and return it as a Document.

    ``text`` is kept in the Document (the JSON text ``data`` was parsed from). With
    ``check_embedded=False`` the hashes of the embedded mission/scene are not checked: only
    for a document this process has just made from them (:func:`validated_document`).

    Raises
    ------
    ArtefactError
        Not an stlmission artefact, of another kind than ``expected_kind``, an unknown
        major version, or a body that does not match its schema (the message carries the
        JSON path of the first error).
    """
    if not isinstance(data, dict):
        raise ArtefactError(f"{source}: $: expected a JSON object, got {type(data).__name__}")
    _validate(data, "envelope-1", source)
    schema = data["schema"]
    kind = schema[len(_PREFIX) :]
    if kind not in SCHEMA_VERSIONS:
        raise ArtefactError(
            f"{source}: $.schema: unknown artefact kind {schema!r}; "
            f"expected one of {', '.join(_PREFIX + k for k in KINDS)}"
        )
    if expected_kind is not None and kind != expected_kind:
        raise ArtefactError(f"{source}: $.schema: expected {_PREFIX}{expected_kind}, got {schema}")
    version = data["schema_version"]
    major = version.split(".")[0]
    supported = SCHEMA_VERSIONS[kind].split(".")[0]
    if major != supported:
        raise ArtefactError(
            f"{source}: $.schema_version: {kind} version {version} is not supported by "
            f"stlmission {__version__} (reads {supported}.x)"
        )
    _validate(data, f"{kind}-{major}", source)
    if check_embedded:
        _check_embedded(data, source)
    return Document(kind, version, data["provenance"], data, text)


#: Embedded inputs and the provenance role whose hash each must match.
_EMBEDDED = {"mission": "mission", "scene": "scene"}


def _check_embedded(data: dict[str, Any], source: str) -> None:
    """The embedded mission (targets) or scene (allocation, plan) must have the hash its
    provenance recorded when the file was written.

    This makes an edit of the copy a later stage works from (a drone's limits, a target
    box) detectable by every reader: validate, refine, report. It detects edits, it is
    no signature: whoever edits and re-hashes can forge it.
    """
    inputs = data["provenance"]["inputs"]
    for key, role in _EMBEDDED.items():
        if key in data and role in inputs:
            digest = canonical_sha256(data[key])
            if digest != inputs[role]:
                raise ArtefactError(
                    f"{source}: $.{key}: was edited after the file was written (sha256 "
                    f"{digest[:12]}... != $.provenance.inputs.{role} {inputs[role][:12]}...)"
                )


def load_document(path: str | Path, expected_kind: str | None = None) -> Document:
    """Read and validate the artefact at ``path`` (``-`` for stdin)."""
    source = "<stdin>" if str(path) == "-" else str(path)
    return parse_document(read_json(path), source, expected_kind)


#: The libraries whose versions can change an artefact's numbers (geometry, solvers, linear
#: algebra), recorded in every artefact's provenance and printed by ``--version --verbose``.
NUMERIC_LIBRARIES = ("numpy", "scipy", "trimesh", "casadi", "highspy", "cvxpy", "pyvrp")


def library_versions() -> dict[str, str]:
    """The Python version and the installed version of each of :data:`NUMERIC_LIBRARIES`.

    Read from the installed distributions' metadata, so nothing heavy is imported.
    """
    import platform
    from importlib import metadata

    versions = {"python": platform.python_version()}
    for name in NUMERIC_LIBRARIES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "not installed"
    return versions


def make_provenance(
    command: str,
    inputs: dict[str, Document | dict[str, Any]] | None = None,
    *,
    options: dict[str, Any] | None = None,
    solvers: dict[str, str] | None = None,
    seed: int | None = None,
) -> dict[str, Any]:
    """Provenance of a new artefact.

    ``inputs`` maps a role (``"targets"``, ``"mission"``...) to the input document; its
    canonical sha256 is recorded so that ``stlmission validate`` can check a chain.
    Paths and timestamps are deliberately not recorded: they would make the output depend
    on where and when it was made; the versions of the numeric libraries are, because they
    can change the numbers (a plan is reproducible bit for bit only with the same ones).
    """
    hashes = {}
    for role, doc in (inputs or {}).items():
        hashes[role] = doc.sha256 if isinstance(doc, Document) else canonical_sha256(doc)
    provenance: dict[str, Any] = {
        "package": "stlmission",
        "package_version": __version__,
        "command": command,
        "inputs": hashes,
        "options": options or {},
        "solvers": solvers or {},
        "libraries": library_versions(),
    }
    if seed is not None:
        provenance["seed"] = seed
    return provenance


def make_document(kind: str, body: dict[str, Any], provenance: dict[str, Any]) -> dict[str, Any]:
    """Wrap ``body`` into an artefact of ``kind`` with the current schema version."""
    if kind not in SCHEMA_VERSIONS:
        raise ValueError(f"Expected one of {KINDS}, got {kind!r}.")
    reserved = {"schema", "schema_version", "provenance"} & set(body)
    if reserved:
        raise ValueError(f"Expected a body without the reserved keys {sorted(reserved)}.")
    if "scene" in body:  # record the embedded scene's hash, checked by every reader
        inputs = {**provenance["inputs"], "scene": canonical_sha256(body["scene"])}
        provenance = {**provenance, "inputs": inputs}
    return {
        "schema": _PREFIX + kind,
        "schema_version": SCHEMA_VERSIONS[kind],
        "provenance": provenance,
        **body,
    }


def validated_document(kind: str, body: dict[str, Any], provenance: dict[str, Any]) -> Document:
    """A new artefact of ``kind``, validated exactly as it will be written (floats rounded).

    Every stage builds its artefact here (:mod:`stlmission.application.stages`, replan, simulate,
    fly): the returned Document holds what a reader of the written file will see, and the
    text to write. The embedded mission/scene hashes are not re-checked: make_document
    has just computed them from the same body.
    """
    text = dumps(make_document(kind, body, provenance))
    return parse_document(
        json.loads(text), f"{kind} (being written)", text=text, check_embedded=False
    )


def write_document(document: dict[str, Any], path: str | Path) -> Document:
    """Validate ``document`` against its own schema, then write it atomically.

    Validation before writing means a bug can never leave an invalid artefact on disk.
    The written text is re-parsed so the returned Document holds exactly what a reader
    will see (floats rounded).
    """
    text = dumps(document)
    parsed = parse_document(json.loads(text), f"{path} (being written)")
    write_text_atomic(text, path)
    return parsed
