"""The one benchmark harness: timing (wall and CPU), medians of repeats, ratios against a
baseline measured in the same run, the machine it ran on, and printing (tables, CSV).

Every benchmark module times through :func:`measure` / :func:`repeat` and reports
medians and :func:`ratio` s, so a figure is always a median of several runs and a
comparison always one against a baseline of the same run (the machine's load moves
both alike).
"""

from __future__ import annotations

import contextlib
import csv
import importlib
import io
import math
import os
import platform
import statistics
import subprocess
import sys
import tarfile
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any, Generic, TypeVar

T = TypeVar("T")

#: The root of the checkout the benchmarks run from (its missions/ and scenarios/).
ROOT = Path(__file__).resolve().parents[1]
MISSIONS = ROOT / "missions"


# -- timing --------------------------------------------------------------------------


@dataclass(frozen=True)
class Run(Generic[T]):
    """One timed call: its result, wall and CPU (this process, user + system) seconds."""

    value: T
    wall_s: float
    cpu_s: float


def measure(fn: Callable[[], T]) -> Run[T]:
    """Call ``fn`` once and time it (wall: ``perf_counter``; CPU: ``process_time``)."""
    wall, cpu = time.perf_counter(), time.process_time()
    value = fn()
    return Run(value, time.perf_counter() - wall, time.process_time() - cpu)


def repeat(fn: Callable[[], T], runs: int) -> list[Run[T]]:
    """``runs`` timed calls of ``fn``, in order."""
    if runs < 1:
        raise ValueError("Expected runs >= 1.")
    return [measure(fn) for _ in range(runs)]


def timed(fn: Callable[[], T], runs: int) -> tuple[T, float]:
    """The last result of ``runs`` calls of ``fn`` and their median wall time (s)."""
    done = repeat(fn, runs)
    return done[-1].value, statistics.median(r.wall_s for r in done)


@dataclass(frozen=True)
class ChildRun:
    """One timed child process: exit code, wall time, CPU time (its user + system, from
    ``os.wait4``) and, if asked for, its standard error."""

    exit_code: int
    wall_s: float
    cpu_s: float
    stderr: str = ""


def run_child(
    command: list[str],
    env: dict[str, str] | None = None,
    capture_stderr: bool = False,
    cwd: Path | None = None,
) -> ChildRun:
    """Run ``command`` (output discarded, standard error kept if ``capture_stderr``) and
    time it; its CPU time includes the processes it waited for (e.g. its workers)."""
    began = time.perf_counter()
    process = subprocess.Popen(
        command,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE if capture_stderr else subprocess.DEVNULL,
        env=env,
        cwd=cwd,
    )
    err = ""
    if process.stderr is not None:
        with process.stderr:
            err = process.stderr.read().decode()
    _, status, usage = os.wait4(process.pid, 0)
    process.returncode = os.waitstatus_to_exitcode(status)
    wall = time.perf_counter() - began
    return ChildRun(process.returncode, wall, usage.ru_utime + usage.ru_stime, err)


def package_at(commit: str, folder: Path) -> Path:
    """The ``stlmission`` package of ``commit`` of this checkout, extracted into ``folder``
    (``git archive``): the baseline a benchmark times today's code against. Returns
    ``folder``, the path to put first on ``PYTHONPATH``."""
    archive = subprocess.run(
        ["git", "-C", str(ROOT), "archive", commit, "stlmission"],
        check=True,
        capture_output=True,
    ).stdout
    with tarfile.open(fileobj=io.BytesIO(archive)) as tar:
        tar.extractall(folder, filter="data")
    return folder


def python_with(package: Path, *args: str) -> tuple[list[str], dict[str, str]]:
    """The command and environment of a child Python that imports ``stlmission`` from
    ``package`` (a folder holding it) and the benchmarks from this checkout (``-P``: the
    current folder is not put first)."""
    path = os.pathsep.join([str(package), str(ROOT)])
    return [sys.executable, "-P", *args], {**os.environ, "PYTHONPATH": path}


def plan_of(mission: str, out: str) -> Path:
    """The plan of ``mission``: ``out/<mission stem>/plan.json``, planned there with
    ``stlmission run --no-plots --no-fly`` unless it is there already (the benchmarks fly
    it themselves)."""
    folder = Path(out) / Path(mission).stem
    plan = folder / "plan.json"
    if not plan.exists():
        command = [sys.executable, "-m", "stlmission", "-q", "run", mission]
        subprocess.run([*command, "-o", str(folder), "--no-plots", "--no-fly"], check=True)
    return plan


def median(values: Iterable[float | None]) -> float | None:
    """The median of the known values (``None`` and NaN left out; ``None`` if none)."""
    known = [v for v in values if v is not None and not math.isnan(v)]
    return statistics.median(known) if known else None


def ratio(value: float | None, baseline: float | None) -> float:
    """``value / baseline`` (NaN when either is unknown or the baseline is 0)."""
    if value is None or baseline is None or baseline == 0:
        return math.nan
    return value / baseline


# -- the machine ---------------------------------------------------------------------


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (``None`` where the OS has none)."""
    return list(os.getloadavg()) if hasattr(os, "getloadavg") else None


def machine_info() -> dict[str, Any]:
    """CPU model, cores, load, Python and solver versions."""
    cpu = platform.processor() or platform.machine()
    with contextlib.suppress(OSError), open("/proc/cpuinfo") as fh:
        for line in fh:
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        usable = os.cpu_count() or 1
    versions = {}
    for pkg in ("stlmission", "numpy", "casadi", "highspy", "cvxpy", "rtamt", "trimesh"):
        try:
            versions[pkg] = metadata.version(pkg)
        except metadata.PackageNotFoundError:
            versions[pkg] = None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "usable_cores": usable,
        "load_average": load_average(),
        "python": platform.python_version(),
        "implementation": platform.python_implementation(),
        "platform": platform.platform(),
        "versions": versions,
        "started": time.strftime("%Y-%m-%d %H:%M:%S %z"),
    }


def print_machine(info: dict[str, Any]) -> None:
    v = info["versions"]
    load = info["load_average"]
    print(f"machine: {info['cpu']}, {info['cores']} cores ({info['usable_cores']} usable)")
    if load:
        print(f"load average at start: {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")
    print(f"python {info['python']} ({info['implementation']}) on {info['platform']}")
    print(
        "versions: "
        + ", ".join(f"{k} {v[k]}" for k in v if v[k] is not None)
        + (", rtamt missing" if v.get("rtamt") is None else "")
    )


#: Imported before any timing, so the first timed run does not pay for them.
HEAVY_MODULES = (
    "casadi",
    "cvxpy",
    "matplotlib.pyplot",
    "trimesh",
    "stlmission.allocation.guess",
    "stlmission.allocation.milp",
    "stlmission.plots",
    "stlmission.refinement",
    "stlmission.report",
)


def warm_imports() -> None:
    """Import the heavy libraries once (matplotlib with the Agg backend)."""
    import matplotlib

    matplotlib.use("Agg")
    for name in HEAVY_MODULES:
        importlib.import_module(name)


# -- printing ------------------------------------------------------------------------


def fmt(value: Any, spec: str = ".2f", width: int = 8) -> str:
    """``value`` right-aligned in ``width`` with ``spec`` (``-`` when unknown)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return f"{'-':>{width}}"
    if isinstance(value, str):
        return f"{value:>{width}}"
    return f"{value:>{width}{spec}}"


def pct(fraction: float | None, spec: str, width: int) -> str:
    """A fraction as a percentage, right-aligned in ``width`` (``-`` when unknown)."""
    return f"{'-':>{width}}" if fraction is None else f"{100 * fraction:>{width - 1}{spec}}%"


def print_table(title: str, columns: list[tuple[str, int]], rows: list[list[str]]) -> None:
    """A titled table: the first column (a name) left-aligned, the numbers right-aligned."""
    print()
    print(title)
    header = " ".join(
        f"{name:<{width}}" if k == 0 else f"{name:>{width}}"
        for k, (name, width) in enumerate(columns)
    )
    print(header)
    print("-" * len(header))
    for row in rows:
        print(" ".join(row))
    sys.stdout.flush()


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    """The rows as CSV, columns in order of first appearance (nothing if no rows)."""
    if not rows:
        return
    keys: list[str] = []
    for row in rows:
        keys += [k for k in row if k not in keys]
    with open(path, "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=keys)
        writer.writeheader()
        writer.writerows(rows)
