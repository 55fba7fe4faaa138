"""Reading untrusted nested mappings field by field, with the path of every error.

Used by the mission loader (and by other YAML inputs such as event files) so that
every complaint names the file, the field path and what was expected, and unknown keys
are errors rather than silently ignored typos.
"""

from __future__ import annotations

import difflib
import math
from collections.abc import Mapping, Sequence
from typing import Any, NoReturn, TypeVar

from stlmission.kernel.errors import InputError

T = TypeVar("T")
_MISSING: Any = object()

#: Largest magnitude of any number in an input file (metres, seconds, m/s...): 1000 km
#: or 11 days is beyond any inspection mission, and keeps every product of two inputs
#: far from overflow (``hub_height_m: 1e300`` would otherwise break the geometry).
MAX_MAGNITUDE = 1e6
#: Largest integer field (iterations, counts, seeds).
MAX_INTEGER = 10**9


class Fields:
    """A view of one mapping of an input file that knows where it is.

    Parameters
    ----------
    data
        The mapping read from the file.
    source
        The file name, used in messages.
    path
        The field path of ``data`` in the file, e.g. ``fleet[1].home_m``.
    error
        The exception class to raise (an :class:`InputError` subclass).
    """

    def __init__(
        self,
        data: Any,
        source: str,
        path: str = "",
        error: type[InputError] = InputError,
    ) -> None:
        self.source = source
        self.path = path
        self.error = error
        if not isinstance(data, Mapping):
            self.fail(f"expected a mapping, got {_describe(data)}")
        self.data: Mapping[str, Any] = data
        self._seen: set[str] = set()
        self._known: set[str] = set()  # keys asked about with has(): candidates for finish()

    def where(self, key: str | int | None = None) -> str:
        if key is None:
            return self.path or "(top level)"
        if isinstance(key, int):
            return f"{self.path}[{key}]"
        return f"{self.path}.{key}" if self.path else key

    def fail(self, message: str, key: str | int | None = None) -> NoReturn:
        raise self.error(f"{self.source}: {self.where(key)}: {message}")

    def _get(self, key: str, default: Any) -> Any:
        self._seen.add(key)
        if key in self.data:
            return self.data[key]
        if default is _MISSING:
            self._fail_on_typo_of(key)
            self.fail("required field is missing", key)
        return default

    def _fail_on_typo_of(self, *keys: str) -> None:
        # A required key that is missing next to an unknown one close to it is a typo:
        # say so, rather than "missing", which sends the reader looking elsewhere.
        unread = [str(k) for k in self.data if k not in self._seen | self._known]
        for key in keys:
            for typo in difflib.get_close_matches(key, unread, n=1, cutoff=0.6):
                self.fail(f"unknown key {typo!r} (did you mean {key!r}?)")

    def value(self, key: str, default: Any = _MISSING) -> Any:
        """The raw value at ``key``, for a caller that checks it itself."""
        return self._get(key, default)

    def has(self, key: str) -> bool:
        self._known.add(key)
        return key in self.data

    def one_of(self, *keys: str) -> str:
        """The one of ``keys`` that is present; fail if none or several are.

        With none present, an unknown key close to one of them is reported as its typo.
        """
        present = [key for key in keys if self.has(key)]
        if len(present) == 1:
            return present[0]
        if not present:
            self._fail_on_typo_of(*keys)
        names = " or ".join(repr(key) for key in keys)
        got = f", got {' and '.join(repr(key) for key in present)}" if present else ""
        self.fail(f"expected exactly one of {names}{got}")

    def sub(self, key: str, default: Any = _MISSING) -> Fields:
        """The nested mapping at ``key`` (an empty one if absent and ``default={}``)."""
        value = self._get(key, default)
        return Fields(value, self.source, self.where(key), self.error)

    def items(self, key: str, default: Any = _MISSING) -> list[Fields]:
        """A list of nested mappings at ``key``."""
        value = self._get(key, default)
        if not isinstance(value, list):
            self.fail(f"expected a list, got {_describe(value)}", key)
        return [
            Fields(item, self.source, f"{self.where(key)}[{i}]", self.error)
            for i, item in enumerate(value)
        ]

    def number(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        minimum: float | None = None,
        exclusive_minimum: float | None = None,
        maximum: float | None = None,
    ) -> float:
        value = self._get(key, default)
        return _number(self, key, value, minimum, exclusive_minimum, maximum)

    def optional_number(self, key: str, **bounds: float) -> float | None:
        if self.data.get(key) is None:
            self._seen.add(key)
            return None
        return self.number(key, **bounds)

    def integer(self, key: str, default: Any = _MISSING, *, minimum: int | None = None) -> int:
        value = self._get(key, default)
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(f"expected an integer, got {_describe(value)}", key)
        if minimum is not None and value < minimum:
            self.fail(f"expected an integer >= {minimum}, got {value}", key)
        if abs(value) > MAX_INTEGER:
            self.fail(f"expected an integer of magnitude <= {MAX_INTEGER:.0e}", key)
        return value

    def string(self, key: str, default: Any = _MISSING, *, choices: Sequence[str] = ()) -> str:
        value = self._get(key, default)
        if not isinstance(value, str) or not value:
            self.fail(f"expected a non-empty string, got {_describe(value)}", key)
        if choices and value not in choices:
            self.fail(f"expected one of {', '.join(choices)}, got {value!r}", key)
        return value

    def boolean(self, key: str, default: Any = _MISSING) -> bool:
        value = self._get(key, default)
        if not isinstance(value, bool):
            self.fail(f"expected true or false, got {_describe(value)}", key)
        return value

    def vector(
        self,
        key: str,
        default: Any = _MISSING,
        *,
        length: int = 3,
        minimum: float | None = None,
        exclusive_minimum: float | None = None,
    ) -> tuple[float, ...]:
        value = self._get(key, default)
        if not isinstance(value, list) or len(value) != length:
            self.fail(f"expected a list of {length} numbers, got {_describe(value)}", key)
        return tuple(
            _number(self, key, v, minimum, exclusive_minimum, None, index=i)
            for i, v in enumerate(value)
        )

    def numbers(
        self, key: str, default: Any = _MISSING, *, minimum: float | None = None
    ) -> tuple[float, ...]:
        """A non-empty list of numbers of any length."""
        value = self._get(key, default)
        if not isinstance(value, list) or not value:
            self.fail(f"expected a non-empty list of numbers, got {_describe(value)}", key)
        return tuple(
            _number(self, key, v, minimum, None, None, index=i) for i, v in enumerate(value)
        )

    def strings(self, key: str, default: Any = _MISSING) -> tuple[str, ...]:
        value = self._get(key, default)
        if not isinstance(value, list) or not all(isinstance(v, str) and v for v in value):
            self.fail(f"expected a list of strings, got {_describe(value)}", key)
        return tuple(value)

    def number_map(self, key: str, *, exclusive_minimum: float = 0.0) -> dict[str, float]:
        sub = self.sub(key, {})
        result = {}
        for name in sub.data:
            if not isinstance(name, str):
                sub.fail(f"expected string keys, got {_describe(name)}")
            result[name] = sub.number(name, exclusive_minimum=exclusive_minimum)
        return result

    def finish(self) -> None:
        """Fail on the first key that no reader asked for: a typo must not pass silently."""
        for key in self.data:
            if key not in self._seen:
                known = sorted(self._seen | self._known)
                close = difflib.get_close_matches(str(key), known, n=1, cutoff=0.6)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                self.fail(f"unknown key {str(key)!r}{hint}")


def _describe(value: Any) -> str:
    if value is None:
        return "nothing (null)"
    if isinstance(value, bool):
        return f"the boolean {str(value).lower()}"
    if isinstance(value, (int, float)):
        return f"the number {value}"
    if isinstance(value, str):
        shown = value if len(value) <= 40 else value[:37] + "..."
        return f"the string {shown!r}"
    if isinstance(value, list):
        return f"a list of {len(value)} items"
    if isinstance(value, Mapping):
        return "a mapping"
    return type(value).__name__


def _number(
    fields: Fields,
    key: str,
    value: Any,
    minimum: float | None,
    exclusive_minimum: float | None,
    maximum: float | None,
    index: int | None = None,
) -> float:
    where = key if index is None else f"{key}[{index}]"
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        fields.fail(f"expected a number, got {_describe(value)}", where)
    try:
        number = float(value)
    except OverflowError:
        number = math.inf
    if not math.isfinite(number):
        fields.fail(f"expected a finite number, got {value}", where)
    if abs(number) > MAX_MAGNITUDE:
        fields.fail(f"expected a number within ±{MAX_MAGNITUDE:g}, got {number:g}", where)
    if minimum is not None and number < minimum:
        fields.fail(f"expected a number >= {minimum:g}, got {number:g}", where)
    if exclusive_minimum is not None and number <= exclusive_minimum:
        fields.fail(f"expected a number > {exclusive_minimum:g}, got {number:g}", where)
    if maximum is not None and number > maximum:
        fields.fail(f"expected a number <= {maximum:g}, got {number:g}", where)
    return number
