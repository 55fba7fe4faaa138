"""The lock of tested versions: complete for pyproject, applied, and rendered correctly."""

from __future__ import annotations

import importlib.util
import re
import sys
from importlib import metadata
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("lock", ROOT / "scripts" / "lock.py")
assert _spec is not None and _spec.loader is not None
lock = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(lock)

PYTHON = f"{sys.version_info[0]}.{sys.version_info[1]}"


def _requirement_names(extras: set[str]) -> set[str]:
    """Direct requirements of stlmission (with the given extras) for this Python."""
    names = set()
    for req in metadata.requires("stlmission") or []:
        body, _, marker = req.partition(";")
        extra = re.search(r'extra\s*==\s*"([^"]+)"', marker)
        if extra and extra.group(1) not in extras:
            continue
        version = re.search(r"python_version\s*([<>=!]+)\s*\"([0-9.]+)\"", marker)
        if version and not _compare(version.group(1), version.group(2)):
            continue
        names.add(lock._canonical(re.match(r"[A-Za-z0-9._-]+", body.strip()).group(0)))
    return names


def _compare(op: str, bound: str) -> bool:
    have = tuple(sys.version_info[:2])
    want = tuple(int(x) for x in bound.split("."))
    return {
        "<": have < want,
        "<=": have <= want,
        ">=": have >= want,
        ">": have > want,
        "==": have == want,
        "!=": have != want,
    }[op]


def test_every_dependency_is_locked_for_this_python() -> None:
    pins = lock.read_lock(PYTHON)
    missing = _requirement_names({"test", "fly", "study"}) - set(pins)
    assert not missing, f"not in constraints.txt for Python {PYTHON}: {sorted(missing)}"


def test_the_installed_numeric_libraries_are_the_locked_ones() -> None:
    """The install that runs these tests used the lock (README: pip install -c ...)."""
    from stlmission.kernel.artefacts.documents import NUMERIC_LIBRARIES

    pins = lock.read_lock(PYTHON)
    differ = {
        name: (metadata.version(name), pins.get(name))
        for name in NUMERIC_LIBRARIES
        if metadata.version(name) != pins.get(name)
    }
    assert not differ, f"installed vs locked (install with -c constraints.txt): {differ}"


def test_render_merges_equal_pins_and_marks_differences() -> None:
    text = lock.render(
        {
            "3.10": {"numpy": "2.2.6", "typer": "0.20.0"},
            "3.11": {"numpy": "2.4.6", "typer": "0.20.0", "snakemake": "9.27.1"},
        }
    )
    lines = text.splitlines()
    assert "typer==0.20.0" in lines
    assert 'numpy==2.2.6; python_version == "3.10"' in lines
    assert 'numpy==2.4.6; python_version == "3.11"' in lines
    assert 'snakemake==9.27.1; python_version == "3.11"' in lines


def test_read_lock_applies_the_markers(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "constraints.txt"
    path.write_text(
        lock.render(
            {
                "3.10": {"numpy": "2.2.6", "a-b": "1"},
                "3.12": {"numpy": "2.4.6", "a-b": "1"},
                "3.13": {"numpy": "2.4.6", "a-b": "1"},
            }
        )
    )
    monkeypatch.setattr(lock, "LOCK", path)
    assert lock.read_lock("3.10") == {"numpy": "2.2.6", "a-b": "1"}
    assert lock.read_lock("3.13") == {"numpy": "2.4.6", "a-b": "1"}
    assert lock.read_lock("3.11") == {"a-b": "1"}
