"""One codec for the artefacts: dataclasses to JSON and back, driven by their fields.

:func:`encode` walks :func:`dataclasses.fields` of a value (nested dataclasses, tuples,
mappings, enums; numpy arrays are left to :func:`stlmission.kernel.artefacts.dumps`);
:func:`decode` walks the same fields with their type hints (``float``, ``int``,
``bool``, ``str``, ``Literal``, enums, ``X | None``, ``tuple[X, ...]``, fixed tuples
such as ``Vec3``, ``dict[str, X]``/``Mapping``, ``FloatArray``, nested dataclasses,
``Any``). So each layout is written once, as the dataclass.

A field's JSON form is adjusted by its metadata, made with :func:`meta`::

    lo: Vec3 = field(metadata=meta(key="min_m"))             # another JSON key
    gap: float | None = field(default=None, metadata=meta(omit_if=omit_none))
    t: FloatArray = field(metadata=meta(group="samples"))     # in a nested object
    options: Options = field(metadata=meta(inline=True))      # its keys in this object
    wall_s: float = field(metadata=meta(skip=True))           # not in the JSON

and a class may list read-only properties written after its fields and ignored on
reading (``__json_derived__ = ("makespan_s",)``; ``"final.satisfied"`` writes the
property ``satisfied`` in the nested object ``final`` of a ``group``). A key missing on
reading takes the field's default (the optional fields of newer minor versions);
unknown keys are ignored (the JSON Schema, checked before decoding, refuses them).

The members of a union of dataclasses (``tuple[Lost | Delay, ...]``) say which one they
are by a constant key, their tag, declared as ``__json_tag__ = ("type", "lost")``: it is
written first and, on reading, picks the member (and must match when the class is read
on its own).

A class gets ``to_dict``/``from_dict`` from the mixin :class:`JsonCodec`, or only
``to_dict`` from :class:`JsonWritten` when its layout is written and never read back.

Errors carry the JSON path and are worded as the schema validation's
(:func:`stlmission.kernel.artefacts.documents.parse_document`), so a reader sees one style:
``source: $.routes[0].visits[1].start_s: 'x' is not of type 'number'``.
"""

from __future__ import annotations

import collections.abc
import dataclasses
import enum
import functools
import types
import typing
from collections.abc import Callable
from typing import Any, Literal, NoReturn, Self, TypeVar, Union

from stlmission.kernel.errors import ArtefactError, InputError

T = TypeVar("T")
_META = "stlmission.codec"


@dataclasses.dataclass(frozen=True)
class FieldCodec:
    """How one dataclass field is written and read (see the module docstring).

    ``omit_if(value, owner)`` leaves the key out; ``encode(value, owner)`` and
    ``decode(data, path, source)`` replace the generic conversion of the field.
    """

    key: str = ""
    group: str | None = None
    omit_if: Callable[[Any, Any], bool] | None = None
    skip: bool = False
    encode: Callable[[Any, Any], Any] | None = None
    decode: Callable[[Any, str, str], Any] | None = None
    inline: bool = False


def meta(
    *,
    key: str = "",
    group: str | None = None,
    omit_if: Callable[[Any, Any], bool] | None = None,
    skip: bool = False,
    encode: Callable[[Any, Any], Any] | None = None,
    decode: Callable[[Any, str, str], Any] | None = None,
    inline: bool = False,
) -> dict[str, FieldCodec]:
    """Field metadata for :func:`dataclasses.field`: ``field(metadata=meta(...))``.

    Parameters
    ----------
    key
        The JSON key (default: the field name).
    group
        Name of a nested object the key is written in (and read from).
    omit_if
        ``(value, owner) -> bool``: leave the key out (e.g. :func:`omit_none`).
    skip
        The field is in-memory only: not written, and its default on reading.
    encode, decode
        Replace the generic conversion: ``encode(value, owner) -> JSON`` and
        ``decode(data, path, source) -> value``.
    inline
        The field (a dataclass, or a tagged union of them) has no key of its own: its
        keys are written in the owner's object (or ``group``), and it is read from
        that object.
    """
    return {_META: FieldCodec(key, group, omit_if, skip, encode, decode, inline)}


def omit_none(value: Any, owner: Any) -> bool:
    """``omit_if`` predicate: leave the key out when the value is ``None``."""
    return value is None


@functools.cache
def _fields(cls: type) -> tuple[tuple[dataclasses.Field[Any], FieldCodec], ...]:
    out = []
    for f in dataclasses.fields(cls):
        spec = f.metadata.get(_META, FieldCodec())
        out.append((f, dataclasses.replace(spec, key=spec.key or f.name)))
    return tuple(out)


@functools.cache
def _hints(cls: type) -> dict[str, Any]:
    return typing.get_type_hints(cls)


def _derived(cls: type) -> tuple[tuple[str | None, str], ...]:
    """(group or ``None``, key) of each derived property of ``cls``; the key is also the
    property's name."""
    out = []
    for entry in getattr(cls, "__json_derived__", ()):
        group, _, key = entry.rpartition(".")
        out.append((group or None, key))
    return tuple(out)


def tag(cls: type) -> tuple[str, str] | None:
    """The ``(key, value)`` tag of ``cls`` (``__json_tag__``), or ``None``."""
    found: tuple[str, str] | None = getattr(cls, "__json_tag__", None)
    return found


def json_keys(cls: type) -> dict[str, FieldCodec | None]:
    """The top-level JSON keys of dataclass ``cls``, each with its field's codec.

    A ``group`` is one key (its codec ``None``), as is each derived property and the tag;
    an ``inline`` field gives its class's keys (each with codec ``None``).
    """
    keys: dict[str, FieldCodec | None] = {}
    marker = tag(cls)
    if marker is not None:
        keys[marker[0]] = None
    for f, spec in _fields(cls):
        if spec.inline and spec.group is None:
            keys.update(dict.fromkeys(_inline_keys(_hints(cls)[f.name])))
        elif not spec.skip:
            keys[spec.group or spec.key] = None if spec.group else spec
    keys.update(dict.fromkeys(group or key for group, key in _derived(cls)))
    return keys


def _inline_keys(hint: Any) -> list[str]:
    """The keys an ``inline`` field of type ``hint`` writes: its dataclass's, or every
    member's of a (tagged) union."""
    if typing.get_origin(hint) in (Union, types.UnionType):
        members = [a for a in typing.get_args(hint) if a is not type(None)]
        return list(dict.fromkeys(k for a in members for k in json_keys(a)))
    return list(json_keys(hint))


def group_keys(cls: type, group: str) -> dict[str, FieldCodec]:
    """The JSON keys of the fields (and derived properties) of ``cls`` written in the
    nested object ``group``."""
    keys: dict[str, FieldCodec] = {}
    for f, spec in _fields(cls):
        if spec.group == group and spec.inline:
            keys.update({k: FieldCodec(k, group) for k in _inline_keys(_hints(cls)[f.name])})
        elif spec.group == group and not spec.skip:
            keys[spec.key] = spec
    keys.update({key: FieldCodec(key, group) for g, key in _derived(cls) if g == group})
    return keys


def field_hint(cls: type, spec: FieldCodec) -> Any:
    """The type hint of the field of ``cls`` that ``spec`` belongs to."""
    for f, s in _fields(cls):
        if s is spec:
            return _hints(cls)[f.name]
    raise KeyError(spec.key)


# ------------------------------------------------------------------------ encoding


def encode(value: Any) -> Any:
    """``value`` as JSON-ready data: dataclasses by their fields, tuples as lists,
    mappings with string keys, enums by value; numbers, strings, ``None`` and numpy
    arrays as they are (:func:`stlmission.kernel.artefacts.dumps` writes arrays).

    A dataclass with a hand-written ``to_dict`` (not the mixins') is written by it, so a
    class not converted yet keeps its layout inside a converted one.
    """
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        cls: Any = type(value)
        if getattr(cls, "to_dict", JsonWritten.to_dict) is not JsonWritten.to_dict:
            return value.to_dict()  # type: ignore[attr-defined]
        return encode_fields(value)
    if isinstance(value, enum.Enum):
        return value.value
    if isinstance(value, collections.abc.Mapping):
        return {str(k): encode(v) for k, v in value.items()}
    if isinstance(value, (tuple, list)):
        return [encode(v) for v in value]
    return value


def encode_fields(obj: Any) -> dict[str, Any]:
    """The dataclass ``obj`` written by its fields and their metadata (what
    :func:`encode` does unless the class has its own ``to_dict``)."""
    cls: type = type(obj)
    marker = tag(cls)
    out: dict[str, Any] = {} if marker is None else {marker[0]: marker[1]}
    for f, spec in _fields(cls):
        if spec.skip:
            continue
        value = getattr(obj, f.name)
        if spec.omit_if is not None and spec.omit_if(value, obj):
            continue
        target = out if spec.group is None else out.setdefault(spec.group, {})
        data = spec.encode(value, obj) if spec.encode else encode(value)
        if spec.inline:
            target.update(data)
        else:
            target[spec.key] = data
    for group, name in _derived(cls):
        target = out if group is None else out.setdefault(group, {})
        target[name] = encode(getattr(obj, name))
    return out


# ------------------------------------------------------------------------ decoding


def decode(cls: type[T], data: Any, path: str = "$", *, source: str = "<artefact>") -> T:
    """Build a ``cls`` (a dataclass) from its JSON form ``data`` found at ``path``.

    Raises
    ------
    ArtefactError
        ``source: path: message`` for the first value that does not fit its field
        (missing key, wrong type, wrong length, a value the class refuses).
    """
    return typing.cast(T, _decode(cls, data, path, source))


def _fail(source: str, path: str, message: str) -> NoReturn:
    raise ArtefactError(f"{source}: {path}: {message}")


def _shown(data: Any) -> str:
    text = repr(data)
    return text if len(text) < 200 else text[:200] + "..."


def _not_of_type(data: Any, kind: str, path: str, source: str) -> NoReturn:
    _fail(source, path, f"{_shown(data)} is not of type '{kind}'")


def _decode(hint: Any, data: Any, path: str, source: str) -> Any:
    if hint is Any:
        return data
    if isinstance(hint, type) and dataclasses.is_dataclass(hint):
        return _decode_dataclass(hint, data, path, source)
    origin = typing.get_origin(hint)
    if origin in (Union, types.UnionType):
        return _decode_union(hint, data, path, source)
    if origin is Literal:
        choices = typing.get_args(hint)
        if isinstance(data, bool) or data not in choices:
            _fail(source, path, f"{_shown(data)} is not one of {list(choices)!r}")
        return data
    if origin is tuple:
        return _decode_tuple(hint, data, path, source)
    if origin in (dict, collections.abc.Mapping):
        if not isinstance(data, dict):
            _not_of_type(data, "object", path, source)
        value_hint = typing.get_args(hint)[1]
        return {k: _decode(value_hint, v, f"{path}.{k}", source) for k, v in data.items()}
    if _is_ndarray(origin):
        return _decode_array(data, path, source)
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(data)
        except ValueError:
            values = [m.value for m in hint]
            _fail(source, path, f"{_shown(data)} is not one of {values!r}")
    return _decode_scalar(hint, data, path, source)


def _is_ndarray(origin: Any) -> bool:
    """Whether a hint's origin is ``numpy.ndarray``, also through a PEP 695 alias: from
    numpy 2.5 on, ``NDArray`` is a ``TypeAliasType`` whose ``__value__`` is the ndarray."""
    while origin is not None and hasattr(origin, "__value__"):
        origin = typing.get_origin(origin.__value__)
    return origin is not None and getattr(origin, "__name__", "") == "ndarray"


def _decode_scalar(hint: Any, data: Any, path: str, source: str) -> Any:
    if hint is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            _not_of_type(data, "number", path, source)
        return float(data)
    if hint is int:
        if isinstance(data, bool) or not isinstance(data, int):
            _not_of_type(data, "integer", path, source)
        return data
    if hint is bool:
        if not isinstance(data, bool):
            _not_of_type(data, "boolean", path, source)
        return data
    if hint is str:
        if not isinstance(data, str):
            _not_of_type(data, "string", path, source)
        return data
    raise TypeError(f"The artefact codec cannot decode a field of type {hint!r} ({path}).")


def _decode_union(hint: Any, data: Any, path: str, source: str) -> Any:
    args = typing.get_args(hint)
    if data is None and type(None) in args:
        return None
    rest = [a for a in args if a is not type(None)]
    if len(rest) == 1:
        return _decode(rest[0], data, path, source)
    tags = [tag(a) if isinstance(a, type) else None for a in rest]
    keys = {t[0] for t in tags if t is not None}
    if None in tags or len(keys) != 1:
        raise TypeError(f"The artefact codec cannot decode the union {hint!r} ({path}).")
    (key,) = keys
    if not isinstance(data, dict):
        _not_of_type(data, "object", path, source)
    if key not in data:
        _fail(source, path, f"'{key}' is a required property")
    values = [t[1] for t in tags if t is not None]
    if data[key] not in values:
        _fail(source, f"{path}.{key}", f"{_shown(data[key])} is not one of {values!r}")
    return _decode(rest[values.index(data[key])], data, path, source)


def _decode_tuple(hint: Any, data: Any, path: str, source: str) -> tuple[Any, ...]:
    if not isinstance(data, list):
        _not_of_type(data, "array", path, source)
    args = typing.get_args(hint)
    if len(args) == 2 and args[1] is Ellipsis:
        return tuple(_decode(args[0], v, f"{path}[{i}]", source) for i, v in enumerate(data))
    if len(data) != len(args):
        _fail(source, path, f"expected {len(args)} items, got {len(data)}")
    return tuple(_decode(a, v, f"{path}[{i}]", source) for i, (a, v) in enumerate(zip(args, data)))


def _decode_array(data: Any, path: str, source: str) -> Any:
    import numpy as np

    try:
        array = np.asarray(data, dtype=float)
    except (TypeError, ValueError):
        _fail(source, path, "expected a rectangular array of numbers")
    return array


def _decode_dataclass(cls: type, data: Any, path: str, source: str) -> Any:
    if not isinstance(data, dict):
        _not_of_type(data, "object", path, source)
    marker = tag(cls)
    if marker is not None and data.get(marker[0]) != marker[1]:
        where = f"{path}.{marker[0]}"
        _fail(source, where, f"{_shown(data.get(marker[0]))} is not one of {[marker[1]]!r}")
    hints = _hints(cls)
    kwargs: dict[str, Any] = {}
    for f, spec in _fields(cls):
        if spec.skip or not f.init:
            continue
        container, where = data, path
        if spec.group is not None:
            where = f"{path}.{spec.group}"
            container = data.get(spec.group, {})
            if not isinstance(container, dict):
                _not_of_type(container, "object", where, source)
        if spec.inline:
            decoded = spec.decode or functools.partial(_decode, hints[f.name])
            kwargs[f.name] = decoded(container, where, source)
            continue
        if spec.key not in container:
            has_default = not (
                f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            )
            if not has_default:
                _fail(source, where, f"'{spec.key}' is a required property")
            continue
        sub = f"{where}.{spec.key}"
        value = container[spec.key]
        if spec.decode is not None:
            kwargs[f.name] = spec.decode(value, sub, source)
        else:
            kwargs[f.name] = _decode(hints[f.name], value, sub, source)
    try:
        return cls(**kwargs)
    except (ValueError, InputError) as exc:
        _fail(source, path, str(exc))


# --------------------------------------------------------------------------- mixin


class JsonWritten:
    """Mixin giving a dataclass ``to_dict`` through :func:`encode`: for a layout that is
    written and never read back (``skip`` fields without defaults, summaries of
    derived values), so it offers no ``from_dict`` that could not work."""

    __slots__ = ()

    def to_dict(self) -> dict[str, Any]:
        """The JSON form of this object (see :mod:`stlmission.kernel.artefacts.codec`)."""
        out: dict[str, Any] = encode(self)
        return out


class JsonCodec(JsonWritten):
    """Mixin giving a dataclass ``to_dict``/``from_dict`` through :func:`encode` and
    :func:`decode`, for callers that prefer methods."""

    __slots__ = ()

    @classmethod
    def from_dict(cls, data: Any, source: str = "<artefact>", path: str = "$") -> Self:
        """Read the object from its JSON form ``data`` (at ``path`` in ``source``).

        Raises
        ------
        ArtefactError
            A value does not fit its field; the message names its JSON path.
        """
        return decode(cls, data, path, source=source)
