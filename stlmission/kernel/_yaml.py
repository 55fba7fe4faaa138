"""Reading untrusted YAML (missions, event and scenario files) within explicit limits.

``yaml.safe_load`` plus what it does not refuse on its own: duplicate keys (the last one
would silently win), nesting deeper than :data:`MAX_YAML_DEPTH` (PyYAML recurses and
would die with ``RecursionError``), documents that expand through aliases to more than
:data:`MAX_YAML_VALUES` values (a 37 kB "billion laughs" file would otherwise become a
gigantic mission), and integer literals too long to be a quantity.
"""

from __future__ import annotations

from typing import Any

from stlmission.kernel.errors import InputError

MAX_YAML_DEPTH = 64
MAX_YAML_VALUES = 100_000
MAX_INTEGER_DIGITS = 18


def _loader_class() -> Any:
    import yaml

    class StrictLoader(yaml.SafeLoader):
        """SafeLoader refusing duplicate keys, deep nesting and long integers."""

        depth = 0

        def compose_node(self, parent: Any, index: Any) -> Any:
            self.depth += 1
            try:
                if self.depth > MAX_YAML_DEPTH:
                    mark = self.peek_event().start_mark
                    raise yaml.constructor.ConstructorError(
                        None, None, f"nested deeper than {MAX_YAML_DEPTH} levels", mark
                    )
                return super().compose_node(parent, index)
            finally:
                self.depth -= 1

        def construct_mapping(self, node: Any, deep: bool = False) -> Any:
            seen: set[Any] = set()
            for key_node, _ in node.value:
                key = self.construct_object(key_node, deep=deep)
                try:
                    duplicate = key in seen
                    seen.add(key)
                except TypeError:  # unhashable key: safe_load refuses it itself
                    continue
                if duplicate:
                    raise yaml.constructor.ConstructorError(
                        None, None, f"duplicate key {key!r}", key_node.start_mark
                    )
            return super().construct_mapping(node, deep=deep)

        def construct_yaml_int(self, node: Any) -> Any:
            digits = str(node.value).lstrip("+-").replace("_", "")
            if len(digits) > MAX_INTEGER_DIGITS:
                raise yaml.constructor.ConstructorError(
                    None,
                    None,
                    f"integer of {len(digits)} digits (the limit is {MAX_INTEGER_DIGITS})",
                    node.start_mark,
                )
            return super().construct_yaml_int(node)

    StrictLoader.add_constructor("tag:yaml.org,2002:int", StrictLoader.construct_yaml_int)
    return StrictLoader


def load_yaml(
    text: str, source: str, error: type[InputError] = InputError, invalid: str = "invalid YAML"
) -> Any:
    """Parse ``text`` (read from ``source``) within the limits above.

    Raises
    ------
    InputError
        Of class ``error``: ``source:line:column: <invalid>: problem``.
    """
    import yaml

    try:
        data = yaml.load(text, Loader=_loader_class())  # a SafeLoader subclass
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f":{mark.line + 1}:{mark.column + 1}" if mark else ""
        problem = getattr(exc, "problem", None) or str(exc).splitlines()[0]
        raise error(f"{source}{where}: {invalid}: {problem}") from None
    except RecursionError:
        raise error(f"{source}: {invalid}: nested deeper than {MAX_YAML_DEPTH} levels") from None
    if _count_values(data, MAX_YAML_VALUES) > MAX_YAML_VALUES:
        raise error(
            f"{source}: {invalid}: expands (aliases included) to more than "
            f"{MAX_YAML_VALUES:,} values"
        )
    return data


def _count_values(value: Any, limit: int) -> int:
    """Values of ``value`` counting every alias expansion; stops once past ``limit``."""
    count = 0
    stack = [value]
    while stack and count <= limit:
        item = stack.pop()
        count += 1
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return count
