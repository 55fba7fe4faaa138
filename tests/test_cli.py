"""The CLI front door: instant help, version, no heavy imports at start-up."""

from __future__ import annotations

import subprocess
import sys

import pytest

from stlmission import __version__


def test_version(cli) -> None:  # type: ignore[no-untyped-def]
    result = cli("--version")
    assert result.returncode == 0
    assert result.stdout.strip() == f"stlmission {__version__}"


def test_version_verbose_lists_the_numeric_libraries(cli) -> None:  # type: ignore[no-untyped-def]
    from importlib import metadata

    for args in (("--version", "--verbose"), ("-v", "--version")):
        result = cli(*args)
        assert result.returncode == 0
        lines = result.stdout.splitlines()
        assert lines[0] == f"stlmission {__version__}"
        listed = dict(line.split() for line in lines[1:])
        assert listed["numpy"] == metadata.version("numpy")
        assert listed["casadi"] == metadata.version("casadi")
        assert {"python", "scipy", "trimesh", "highspy", "cvxpy", "pyvrp"} <= set(listed)


def test_global_options_without_a_command_are_a_usage_error(cli) -> None:  # type: ignore[no-untyped-def]
    result = cli("--debug")
    assert result.returncode == 2
    assert result.stderr.strip() == "stlmission: error: missing command (see 'stlmission --help')"


def test_help_lists_every_command(cli) -> None:  # type: ignore[no-untyped-def]
    from stlmission.cli import app

    result = cli("--help")
    assert result.returncode == 0
    names = [c.name or c.callback.__name__ for c in app.registered_commands]  # type: ignore[union-attr]
    assert names
    for name in names:
        assert name in result.stdout


def test_importing_the_cli_does_not_import_heavy_libraries() -> None:
    code = (
        "import sys, stlmission.cli\n"
        "heavy = ('casadi', 'cvxpy', 'trimesh', 'matplotlib', 'scipy', 'highspy', 'numpy')\n"
        "heavy = [m for m in heavy if m in sys.modules]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_internal_errors_hide_the_traceback_unless_debug(cli, tmp_path) -> None:  # type: ignore[no-untyped-def]
    missing = tmp_path / "absent.json"
    result = cli("validate", str(missing))
    assert result.returncode == 2
    assert result.stderr.startswith("stlmission: error: ")
    assert "no such file" in result.stderr
    result = cli("--debug", "validate", str(missing))
    assert "Traceback" in result.stderr


def test_blas_runs_on_one_thread_unless_the_caller_says(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    """Artefacts must not depend on the machine's core count (OpenBLAS blocking)."""
    import os

    from stlmission import cli as cli_module

    monkeypatch.setattr(cli_module, "invoke", lambda argv: 0)
    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "4")
    with pytest.raises(SystemExit):
        cli_module.main()
    assert os.environ["OPENBLAS_NUM_THREADS"] == "1"
    assert os.environ["OMP_NUM_THREADS"] == "4"
