"""Size guards of the package source: modules over 600 lines are flagged for review, and
no function is over 120 lines.

A long function holds several steps (issue 15): it may pass the limit only when it is
listed below with its reason. A long module *may* hold several concerns, but its length
alone does not say so, and splitting a module only to get under a line count is how
import circles were made (issue 31): over 600 lines is a warning for review (does it hold
one concern?), not a failure. Lines are counted as ``wc -l`` does; a function's lines run
from its ``def`` to its last line (docstring included, decorators not), methods and
nested functions counted on their own.
"""

from __future__ import annotations

import ast
import textwrap
import warnings
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "stlmission"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120

#: Functions exempt from the function limit (``path::Qualified.name``), with the reason.
ALLOWED_FUNCTIONS: dict[str, str] = {}


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """Qualified name → line count of every function of ``source`` longer than ``limit``."""
    found: dict[str, int] = {}

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
                name = f"{prefix}{child.name}"
                if not isinstance(child, ast.ClassDef):
                    assert child.end_lineno is not None
                    lines = child.end_lineno - child.lineno + 1
                    if lines > limit:
                        found[name] = lines
                visit(child, f"{name}.")
            else:
                visit(child, prefix)

    visit(ast.parse(source), "")
    return found


def _modules() -> list[tuple[str, str]]:
    """(path relative to the repository, source) of every module of the package."""
    return [
        (path.relative_to(ROOT).as_posix(), path.read_text(encoding="utf-8"))
        for path in sorted(PACKAGE.rglob("*.py"))
    ]


class ModuleSizeWarning(UserWarning):
    """A module over the review size."""


@pytest.mark.filterwarnings("always::tests.test_module_size.ModuleSizeWarning")
def test_long_modules_are_flagged_for_review() -> None:
    too_long = {
        name: len(source.splitlines())
        for name, source in _modules()
        if len(source.splitlines()) > MAX_MODULE_LINES
    }
    if too_long:
        warnings.warn(
            ModuleSizeWarning(
                f"modules over {MAX_MODULE_LINES} lines, for review: does each hold one "
                f"concern? (Split along concerns only, never into an import circle.) {too_long}"
            ),
            stacklevel=1,
        )


def test_no_function_over_the_limit() -> None:
    too_long = {
        f"{name}::{function}": lines
        for name, source in _modules()
        for function, lines in long_functions(source).items()
        if f"{name}::{function}" not in ALLOWED_FUNCTIONS
    }
    assert not too_long, (
        f"functions over {MAX_FUNCTION_LINES} lines (split them into named steps, or "
        f"list them in ALLOWED_FUNCTIONS with a reason): {too_long}"
    )


def test_allow_list_is_current() -> None:
    """Every exemption has a reason and is still needed, so the lists only shrink."""
    sources = dict(_modules())
    stale = []
    for key, reason in ALLOWED_FUNCTIONS.items():
        assert reason.strip(), f"{key}: no reason given"
        name, _, function = key.partition("::")
        if function not in long_functions(sources.get(name, "")):
            stale.append(key)
    assert not stale, f"remove these entries, now within the limits (or gone): {stale}"


def test_long_functions_counts_methods_and_nested_functions() -> None:
    source = textwrap.dedent(
        """\
        def short():
            return 1


        class Holder:
            @property
            def method(self):
                a = 1

                def inner():
                    b = 2
                    return b

                return a + inner()
        """
    )
    assert long_functions(source, limit=2) == {"Holder.method": 8, "Holder.method.inner": 3}
    assert long_functions(source, limit=8) == {}
