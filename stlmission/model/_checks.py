"""Field checks shared by the mission's dataclasses: each failure names its field."""

from __future__ import annotations

import math


class FieldError(ValueError):
    """A value error that names the offending field, so loaders can report its path."""

    def __init__(self, field_name: str, message: str) -> None:
        super().__init__(message)
        self.field_name = field_name


def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) and v > 0 for v in values):
            raise FieldError(name, f"Expected {name} > 0.")


def _finite(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        values = value if isinstance(value, tuple) else (value,)
        if not all(math.isfinite(v) for v in values):
            raise FieldError(name, f"Expected finite {name}.")
