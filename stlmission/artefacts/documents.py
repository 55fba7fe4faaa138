"""Artefact documents: kinds, schema versions, validation and provenance.

A document's body is validated against the JSON Schema of its kind and *major*
version; a document from a newer minor version of the same major is accepted (minor
versions only add optional fields), an unknown major version is refused.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from functools import cache
from importlib import resources
from pathlib import Path
from typing import Any

from stlmission import __version__
from stlmission.artefacts.io import canonical_sha256, dumps, read_json, write_text_atomic
from stlmission.errors import ArtefactError

#: The current schema version written for each artefact kind.
SCHEMA_VERSIONS: dict[str, str] = {
    "targets": "1.2",
    "allocation": "1.2",
    "plan": "1.4",
    "report": "1.1",
    "simulation": "1.3",
    "flight": "1.0",
}
KINDS = tuple(SCHEMA_VERSIONS)
_PREFIX = "stlmission/"


@dataclass(frozen=True)
class Document:
    """A validated artefact: its kind, schema version, provenance and whole JSON object."""

    kind: str
    schema_version: str
    provenance: dict[str, Any]
    data: dict[str, Any] = field(repr=False)

    @property
    def sha256(self) -> str:
        """Canonical hash of the document as recorded by its successors.

        The top-level ``timings`` (wall-clock times, the only non-deterministic field)
        are left out, so that re-running a stage gives its successors the same input
        hash and the whole chain stays byte-identical.
        """
        return canonical_sha256({k: v for k, v in self.data.items() if k != "timings"})


@cache
def _schema(name: str) -> dict[str, Any]:
    text = resources.files("stlmission.artefacts").joinpath(f"schemas/{name}.json").read_text()
    schema: dict[str, Any] = json.loads(text)
    return schema


def _json_path(parts: Any) -> str:
    path = "$"
    for part in parts:
        path += f"[{part}]" if isinstance(part, int) else f".{part}"
    return path


def _validate(instance: Any, schema_name: str, source: str) -> None:
    import jsonschema

    validator = jsonschema.Draft202012Validator(_schema(schema_name))
    errors = sorted(validator.iter_errors(instance), key=lambda e: list(e.absolute_path))
    if errors:
        first = errors[0]
        message = first.message if len(first.message) < 200 else first.message[:200] + "..."
        raise ArtefactError(f"{source}: {_json_path(first.absolute_path)}: {message}")


def parse_document(data: Any, source: str, expected_kind: str | None = None) -> Document:
    """Validate the JSON object ``data`` read from ``source`` and return it as a Document.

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
    _check_embedded(data, source)
    return Document(kind, version, data["provenance"], data)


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

    Every stage builds its artefact here (:mod:`stlmission.pipeline`, replan, simulate,
    fly): the returned Document holds what a reader of the written file will see.
    """
    text = dumps(make_document(kind, body, provenance))
    return parse_document(json.loads(text), f"{kind} (being written)")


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
