"""Deterministic JSON text, canonical hashes and atomic writes.

Determinism rule: floats are rounded on write to :data:`FLOAT_SIGNIFICANT_DIGITS`
significant digits (relative error below 5e-11), keys are sorted, and the layout is
fixed, so the same document always gives the same bytes. NaN and infinities are
refused: an artefact never carries them.
"""

from __future__ import annotations

import hashlib
import json
import math
from pathlib import Path
from typing import Any

from stlmission.kernel._files import read_input_text, write_output
from stlmission.kernel.errors import ArtefactError

FLOAT_SIGNIFICANT_DIGITS = 11
_INDENT = "  "


def round_float(value: float) -> float:
    """Round ``value`` to the documented number of significant digits."""
    if not math.isfinite(value):
        raise ValueError(f"Expected a finite number, got {value!r}.")
    rounded = float(f"{value:.{FLOAT_SIGNIFICANT_DIGITS}g}")
    if not math.isfinite(rounded):  # rounding up next to the largest float overflows
        return value
    return 0.0 if rounded == 0.0 else rounded  # no "-0.0" in artefacts


def normalise(value: Any) -> Any:
    """Return ``value`` as plain JSON types with floats rounded (numpy accepted)."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return value
    if isinstance(value, float):
        return round_float(value)
    if isinstance(value, dict):
        return {str(k): normalise(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [round_float(v) if type(v) is float else normalise(v) for v in value]
    # numpy scalars and arrays, without importing numpy here.
    if hasattr(value, "tolist"):
        return normalise(value.tolist())
    raise TypeError(f"Cannot write {type(value).__name__} to JSON.")


def _is_scalar(value: Any) -> bool:
    return not isinstance(value, (dict, list))


#: ``json.dumps(v, allow_nan=False)`` and ``json.dumps(key)`` without building a new
#: encoder per call (the same class and options, so the same text).
_json_scalar = json.JSONEncoder(allow_nan=False).encode
_key_text = json.JSONEncoder().encode


def _scalar_text(value: Any) -> str:
    """``json.dumps(value, allow_nan=False)``; a finite float is its ``repr``, as in json."""
    if type(value) is float and math.isfinite(value):
        return float.__repr__(value)
    return _json_scalar(value)


def _encode(value: Any, level: int, out: list[str]) -> None:
    pad = _INDENT * level
    if _is_scalar(value):
        out.append(_scalar_text(value))
    elif isinstance(value, list):
        # Rows of numbers stay on one line so that trajectories remain readable.
        if all(_is_scalar(v) for v in value):
            out.append("[" + ", ".join(map(_scalar_text, value)) + "]")
        elif not value:
            out.append("[]")
        else:
            out.append("[\n")
            for i, item in enumerate(value):
                out.append(pad + _INDENT)
                _encode(item, level + 1, out)
                out.append(",\n" if i < len(value) - 1 else "\n")
            out.append(pad + "]")
    else:
        if not value:
            out.append("{}")
            return
        out.append("{\n")
        keys = sorted(value)
        for i, key in enumerate(keys):
            out.append(f"{pad}{_INDENT}{_key_text(key)}: ")
            _encode(value[key], level + 1, out)
            out.append(",\n" if i < len(keys) - 1 else "\n")
        out.append(pad + "}")


def dumps(document: Any) -> str:
    """Deterministic, human-readable JSON text of ``document`` (ends with a newline)."""
    out: list[str] = []
    _encode(normalise(document), 0, out)
    out.append("\n")
    return "".join(out)


def canonical_sha256(document: Any, *, normalised: bool = False) -> str:
    """sha256 of the canonical JSON of ``document``: sorted keys, no whitespace.

    ``normalised=True`` skips :func:`normalise` for a document that is already plain JSON
    with rounded floats (parsed from text :func:`dumps` wrote): rounding is idempotent, so
    the hash is the same.
    """
    plain = document if normalised else normalise(document)
    text = json.dumps(plain, sort_keys=True, separators=(",", ":"), allow_nan=False)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def write_text_atomic(text: str, path: str | Path) -> None:
    """Write ``text`` to ``path`` atomically (``-`` writes to stdout).

    The text goes to a temporary file in the destination folder, which is then renamed
    over the destination: readers never see a half-written file, and a failure leaves
    any previous file untouched. An existing special file (``/dev/null``, a FIFO) is
    written into instead of replaced; see :func:`stlmission.kernel._files.write_output`.
    """
    write_output(text, path)


def read_text(path: str | Path) -> str:
    """Read a regular UTF-8 text file, or stdin when ``path`` is ``-``."""
    return read_input_text(path)


#: Deepest nesting of arrays/objects accepted in a JSON artefact (real ones nest < 10).
MAX_NESTING_DEPTH = 64
#: Longest integer literal accepted (digits): larger ones are no physical quantity.
MAX_INTEGER_DIGITS = 18


def _parse_int(text: str) -> int:
    if len(text.lstrip("-")) > MAX_INTEGER_DIGITS:
        raise ValueError(f"integer of {len(text)} digits (the limit is {MAX_INTEGER_DIGITS})")
    return int(text)


def _parse_float(text: str) -> float:
    value = float(text)
    if not math.isfinite(value):
        raise ValueError(f"number {text[:20]} overflows a double")
    return value


def nesting_depth(value: Any, limit: int) -> int:
    """Depth of nested lists/dicts of ``value``, without recursion; stops past ``limit``."""
    depth = 0
    stack = [(value, 1)]
    while stack:
        item, level = stack.pop()
        if isinstance(item, (list, dict)):
            depth = max(depth, level)
            if depth > limit:
                return depth
            children = item.values() if isinstance(item, dict) else item
            nested = (c for c in children if isinstance(c, (list, dict)))
            stack.extend((child, level + 1) for child in nested)
    return depth


def _reject_constant(name: str) -> float:
    raise ValueError(f"{name} is not allowed")


def read_json(path: str | Path) -> Any:
    """Parse the JSON file at ``path`` (``-`` for stdin).

    NaN/Infinity, numbers overflowing a double, integers of more than
    :data:`MAX_INTEGER_DIGITS` digits and nesting deeper than :data:`MAX_NESTING_DEPTH`
    are refused.
    """
    text = read_text(path)
    name = "<stdin>" if str(path) == "-" else str(path)
    too_deep = ArtefactError(f"{name}: nested deeper than {MAX_NESTING_DEPTH} levels")
    try:
        data = json.loads(
            text,
            parse_constant=_reject_constant,
            parse_int=_parse_int,
            parse_float=_parse_float,
        )
    except json.JSONDecodeError as exc:
        raise ArtefactError(f"{name}:{exc.lineno}:{exc.colno}: invalid JSON: {exc.msg}") from None
    except ValueError as exc:
        raise ArtefactError(f"{name}: invalid JSON: {exc}") from None
    except RecursionError:
        raise too_deep from None
    if nesting_depth(data, MAX_NESTING_DEPTH) > MAX_NESTING_DEPTH:
        raise too_deep
    return data
