"""Every shell command of README.md and docs/ runs, so none goes stale.

Each page's ```sh blocks run in order, with bash (``-e -o pipefail``), in a fresh folder
holding copies of the shipped missions, scenarios, examples and scripts and the output of
``stlmission run missions/mockup_2uav.yaml -o out/ --no-fly`` (what the set-up command
leaves, without the flights of its flight section).
A comment on the line before a block says otherwise:

* ``<!-- doctest: ci -->``: the block is run by ``.ci/run``, which must contain it verbatim;
* ``<!-- doctest: slow -->``: run with ``-m slow`` only (a minute or more);
* ``<!-- doctest: manual (why) -->``: not run (it installs packages, or takes half an
  hour); the reason is required.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest

from .conftest import MISSIONS, ROOT, run_cli

PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
_BLOCK = re.compile(r"(?:<!-- doctest: (?P<mark>[^>]*?) -->\n)?```sh\n(?P<body>.*?)```", re.S)
COPIED = ("missions", "scenarios", "examples", "scripts", "benchmarks", "workflow", "config")


@dataclass(frozen=True)
class Block:
    page: Path
    line: int
    mark: str
    body: str


def blocks(page: Path) -> list[Block]:
    text = page.read_text()
    return [
        Block(page, text[: m.start()].count("\n") + 1, (m["mark"] or "").strip(), m["body"])
        for m in _BLOCK.finditer(text)
    ]


ALL = [b for page in PAGES for b in blocks(page)]


def test_every_block_is_marked_run_slow_ci_or_manual_with_a_reason() -> None:
    assert ALL
    for b in ALL:
        where = f"{b.page.relative_to(ROOT)}:{b.line}"
        assert b.mark in ("", "ci", "slow") or re.fullmatch(r"manual \(.+\)", b.mark), where


def test_ci_blocks_are_what_ci_runs() -> None:
    ci = (ROOT / ".ci" / "run").read_text()
    marked = [b for b in ALL if b.mark == "ci"]
    assert marked
    for b in marked:
        for line in b.body.strip().splitlines():
            assert line in ci.splitlines(), f"{b.page.name}:{b.line}: {line!r} not in .ci/run"


@pytest.fixture(scope="module")
def mockup_out(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("docs-out") / "out"
    result = run_cli(
        "run", str(MISSIONS / "mockup_2uav.yaml"), "-o", str(out), "--no-plots", "--no-fly"
    )
    assert result.returncode == 0, result.stderr
    return out


def _workspace(tmp_path: Path, mockup_out: Path) -> Path:
    for name in COPIED:
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("out*"))
    shutil.copytree(mockup_out, tmp_path / "out")
    return tmp_path


def _run_page(page: Path, selected: list[Block], tmp_path: Path, mockup_out: Path) -> None:
    folder = _workspace(tmp_path, mockup_out)
    bin_dir = str(Path(sys.executable).parent)
    env = dict(
        os.environ,
        MPLBACKEND="Agg",
        HOME=str(tmp_path / "home"),
        SHELL="/bin/bash",
        PATH=bin_dir + os.pathsep + os.environ.get("PATH", ""),
    )
    (tmp_path / "home").mkdir()
    for b in selected:
        run = subprocess.run(
            ["bash", "-e", "-o", "pipefail", "-c", b.body],
            cwd=folder,
            env=env,
            capture_output=True,
            text=True,
            timeout=1800,
            check=False,
        )
        where = f"{page.relative_to(ROOT)}:{b.line}"
        assert run.returncode == 0, (
            f"{where}: exit {run.returncode}\n{b.body}\n{run.stderr[-2000:]}"
        )


def _pages(mark: str) -> list[Path]:
    return [p for p in PAGES if any(b.mark == mark for b in blocks(p))]


@pytest.mark.parametrize("page", _pages(""), ids=lambda p: p.name)
def test_the_commands_of_each_page_run(page: Path, tmp_path: Path, mockup_out: Path) -> None:
    _run_page(page, [b for b in blocks(page) if b.mark == ""], tmp_path, mockup_out)


@pytest.mark.slow
@pytest.mark.parametrize("page", _pages("slow"), ids=lambda p: p.name)
def test_the_slow_commands_of_each_page_run(page: Path, tmp_path: Path, mockup_out: Path) -> None:
    _run_page(page, [b for b in blocks(page) if b.mark == "slow"], tmp_path, mockup_out)
