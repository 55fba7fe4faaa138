"""Versioned JSON artefacts: deterministic writing, validation and provenance.

Every artefact is one JSON object with ``"schema": "stlmission/<kind>"``, a
``"schema_version": "MAJOR.MINOR"`` independent of the package version, a
``"provenance"`` object and a kind-specific body, validated against a JSON Schema that
ships in ``stlmission/kernel/artefacts/schemas/<kind>-<MAJOR>.json``.
"""

from stlmission.kernel.artefacts.documents import (
    KINDS,
    SCHEMA_VERSIONS,
    Document,
    load_document,
    make_document,
    make_provenance,
    parse_document,
    validated_document,
    write_document,
)
from stlmission.kernel.artefacts.io import (
    FLOAT_SIGNIFICANT_DIGITS,
    canonical_sha256,
    dumps,
    read_json,
    write_text_atomic,
)

__all__ = [
    "FLOAT_SIGNIFICANT_DIGITS",
    "KINDS",
    "SCHEMA_VERSIONS",
    "Document",
    "canonical_sha256",
    "dumps",
    "load_document",
    "make_document",
    "make_provenance",
    "parse_document",
    "read_json",
    "validated_document",
    "write_document",
    "write_text_atomic",
]
