"""The study's configuration (study.yaml): sweep axes, checked, expanded into cases and
flights, with the per-job resource estimates the Snakefile declares.

Used by the Snakefile (``load_study(config, source)``) and by the tests; plain Python
with pyyaml, no Snakemake needed. Every error is one line naming the config file and the
field (``study.yaml: fleets[2]: expected an integer >= 1, got 0``).

Layout (see study.yaml for the shipped study)::

    stlmission: stlmission      # the CLI: a command on PATH, or a path
    python: null                # interpreter of the helper scripts (null: Snakemake's)
    out: scripts/study/out      # relative paths: to the repository root
    missions:                   # name -> base mission and how the cases' homes are laid out
      nrel5mw: {base: missions/nrel5mw_3uav.yaml, home_spacing_m: 25, home_y_m: -45,
                home_z_m: 2, workspace_margin_m: 20}   # + optional per-mission axes below
    fleets: [1, 2, 3, 4, 6]     # drones per case
    separations_m: [3, 5, 8, 12]   # Γ_dis (safety.separation_m)
    horizons_s: [600]           # deadlines T_N (horizon_s)
    options: {allocate: [], refine: [], report: [], simulate: []}   # extra CLI options
    flights:                    # Monte-Carlo flights of every plan: winds x seeds
      winds: {light: {gust_std_mps2: [0.05, 0.05, 0.02]},
              strong: {mean_mps2: [0.3, 0, 0], gust_std_mps2: [0.2, 0.2, 0.1]}}
      seeds: [1, 2, 3]

A mission entry may override ``fleets``, ``separations_m`` and ``horizons_s`` for itself.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

STAGES = ("targets", "allocate", "refine", "report")
OPTION_STAGES = ("allocate", "refine", "report", "simulate")
NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9-]*")
MISSION_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]*")
TOP_KEYS = {
    "stlmission", "python", "out", "missions", "fleets", "separations_m", "horizons_s",
    "options", "flights",
}  # fmt: skip
MISSION_KEYS = {
    "base", "home_spacing_m", "home_y_m", "home_z_m", "workspace_margin_m", "fleets",
    "separations_m", "horizons_s",
}  # fmt: skip


class StudyConfigError(ValueError):
    """A study.yaml value that is missing, of the wrong type or out of range."""


def fmt(value: float) -> str:
    """The number as it appears in a case's path: ``3`` for 3.0, ``0.8`` for 0.8."""
    return f"{value:g}"


@dataclass(frozen=True)
class MissionAxis:
    """One base mission of the study and how its cases are generated."""

    name: str
    base: Path
    fleets: tuple[int, ...]
    separations_m: tuple[float, ...]
    horizons_s: tuple[float, ...]
    home_spacing_m: float
    home_y_m: float
    home_z_m: float
    workspace_margin_m: float
    tasks: int
    sample_period_s: float


@dataclass(frozen=True)
class Case:
    """One plan of the study: a base mission with a fleet size, Γ_dis and deadline."""

    mission: MissionAxis
    drones: int
    separation_m: float
    horizon_s: float

    @property
    def path(self) -> str:
        """The case folder under the study's output folder."""
        return (
            f"{self.mission.name}/h{fmt(self.horizon_s)}/d{self.drones}_s{fmt(self.separation_m)}"
        )


@dataclass(frozen=True)
class Wind:
    """One wind level of the Monte-Carlo flights (stlmission simulate's ``wind``)."""

    name: str
    mean_mps2: tuple[float, float, float]
    gust_std_mps2: tuple[float, float, float]
    correlation_time_s: float

    def script_args(self) -> list[str]:
        """The make_scenario.py options for this wind level."""
        return [
            "--gust-std", *map(repr, self.gust_std_mps2), "--mean", *map(repr, self.mean_mps2),
            "--correlation-time", repr(self.correlation_time_s),
        ]  # fmt: skip


@dataclass(frozen=True)
class Study:
    """The checked configuration, expanded."""

    cli: str
    python: str | None
    out: Path
    missions: tuple[MissionAxis, ...]
    cases: tuple[Case, ...]
    winds: tuple[Wind, ...]
    seeds: tuple[int, ...]
    options: dict[str, tuple[str, ...]]

    def case(self, mission: str, horizon: str, drones: str, separation: str) -> Case:
        """The case of a case folder's wildcards (as in :attr:`Case.path`)."""
        for c in self.cases:
            if (c.mission.name, fmt(c.horizon_s), str(c.drones), fmt(c.separation_m)) == (
                mission, horizon, drones, separation,
            ):  # fmt: skip
                return c
        raise KeyError(f"{mission}/h{horizon}/d{drones}_s{separation}: not a case of the study")

    def flights(self) -> list[tuple[Case, Wind, int]]:
        return [(c, w, s) for c in self.cases for w in self.winds for s in self.seeds]


def _where(source: str, field: str) -> str:
    return f"{source}: {field}"


def _coerce(value: Any) -> Any:
    """A number given as text (snakemake --config fleets=[1,2] gives '1', '2') as a number."""
    if isinstance(value, str):
        for kind in (int, float):
            try:
                return kind(value)
            except ValueError:
                pass
    return value


def _number(value: Any, source: str, field: str, minimum: float | None = None,
            positive: bool = False) -> float:  # fmt: skip
    value = _coerce(value)
    ok = isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)
    if ok and positive and not value > 0:
        ok = False
    if ok and minimum is not None and value < minimum:
        ok = False
    if not ok:
        what = "a number > 0" if positive else "a number" if minimum is None else (
            f"a number >= {minimum:g}"
        )  # fmt: skip
        raise StudyConfigError(f"{_where(source, field)}: expected {what}, got {value!r}")
    return float(value)


def _list(value: Any, source: str, field: str) -> list[Any]:
    if not isinstance(value, list) or not value:
        raise StudyConfigError(f"{_where(source, field)}: expected a non-empty list, got {value!r}")
    return value


def _integers(value: Any, source: str, field: str, minimum: int) -> tuple[int, ...]:
    out = []
    for k, v in enumerate(_list(value, source, field)):
        v = _coerce(v)
        if not isinstance(v, int) or isinstance(v, bool) or v < minimum:
            raise StudyConfigError(
                f"{_where(source, f'{field}[{k}]')}: expected an integer >= {minimum}, got {v!r}"
            )
        out.append(v)
    return tuple(dict.fromkeys(out))


def _positives(value: Any, source: str, field: str) -> tuple[float, ...]:
    items = _list(value, source, field)
    out = [_number(v, source, f"{field}[{k}]", positive=True) for k, v in enumerate(items)]
    return tuple(dict.fromkeys(out))


def _vec3(value: Any, source: str, field: str, minimum: float | None) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise StudyConfigError(f"{_where(source, field)}: expected 3 numbers, got {value!r}")
    x, y, z = (_number(v, source, f"{field}[{k}]", minimum) for k, v in enumerate(value))
    return x, y, z


def _unknown(data: dict[str, Any], allowed: set[str], source: str, prefix: str) -> None:
    for key in data:
        if key not in allowed:
            raise StudyConfigError(
                f"{_where(source, prefix + str(key))}: unknown key (expected one of "
                f"{', '.join(sorted(allowed))})"
            )


def _mission_size(base: Path, source: str, field: str) -> tuple[int, float]:
    """Number of tasks and the sample period of a base mission (for the resources)."""
    try:
        data = yaml.safe_load(base.read_text())
        tasks = data.get("tasks", {})
        count = len(tasks.get("pylon", {}).get("targets", [])) + len(
            tasks.get("blades", {}).get("scans", [])
        )
        period = float(data.get("solver", {}).get("sample_period_s", 1.0))
    except (OSError, yaml.YAMLError, AttributeError, TypeError, ValueError) as exc:
        raise StudyConfigError(
            f"{_where(source, field)}: cannot read the mission {base}: {exc}"
        ) from None
    return count, period


def _mission(name: str, data: Any, top: dict[str, Any], root: Path, source: str) -> MissionAxis:
    field = f"missions.{name}"
    if not MISSION_NAME.fullmatch(name):
        raise StudyConfigError(
            f"{_where(source, field)}: a mission name is letters, digits, '_' and '-'"
        )
    if not isinstance(data, dict) or "base" not in data:
        raise StudyConfigError(f"{_where(source, field)}: expected a mapping with a 'base'")
    _unknown(data, MISSION_KEYS, source, field + ".")
    base = Path(str(data["base"]))
    base = base if base.is_absolute() else root / base
    tasks, period = _mission_size(base, source, field + ".base")

    def axis(key: str) -> Any:
        if key in data:
            return data[key], f"{field}.{key}"
        if key not in top:
            raise StudyConfigError(f"{_where(source, key)}: missing (and not set in {field})")
        return top[key], key

    value, where = axis("fleets")
    fleets = _integers(value, source, where, 1)
    value, where = axis("separations_m")
    separations = _positives(value, source, where)
    value, where = axis("horizons_s")
    horizons = _positives(value, source, where)
    spacing = _number(data.get("home_spacing_m", 25.0), source, f"{field}.home_spacing_m",
                      positive=True)  # fmt: skip
    if spacing < 2 * max(separations):
        raise StudyConfigError(
            f"{_where(source, field + '.home_spacing_m')}: expected >= 2 x the largest "
            f"separation ({2 * max(separations):g} m), got {spacing:g}"
        )
    return MissionAxis(
        name=name,
        base=base,
        fleets=fleets,
        separations_m=separations,
        horizons_s=horizons,
        home_spacing_m=spacing,
        home_y_m=_number(data.get("home_y_m", -45.0), source, f"{field}.home_y_m"),
        home_z_m=_number(data.get("home_z_m", 2.0), source, f"{field}.home_z_m"),
        workspace_margin_m=_number(
            data.get("workspace_margin_m", 20.0), source, f"{field}.workspace_margin_m", minimum=0.0
        ),
        tasks=tasks,
        sample_period_s=period,
    )


def _winds(flights: dict[str, Any], source: str) -> tuple[Wind, ...]:
    winds = flights.get("winds") or {}
    if not isinstance(winds, dict):
        raise StudyConfigError(f"{_where(source, 'flights.winds')}: expected a mapping")
    out = []
    for name, w in winds.items():
        field = f"flights.winds.{name}"
        if not NAME.fullmatch(str(name)):
            raise StudyConfigError(
                f"{_where(source, field)}: a wind name is letters, digits and '-'"
            )
        if not isinstance(w, dict) or "gust_std_mps2" not in w:
            raise StudyConfigError(
                f"{_where(source, field)}: expected a mapping with 'gust_std_mps2'"
            )
        _unknown(w, {"mean_mps2", "gust_std_mps2", "correlation_time_s"}, source, field + ".")
        out.append(
            Wind(
                name=str(name),
                mean_mps2=_vec3(w.get("mean_mps2", [0, 0, 0]), source, f"{field}.mean_mps2", None),
                gust_std_mps2=_vec3(w["gust_std_mps2"], source, f"{field}.gust_std_mps2", 0.0),
                correlation_time_s=_number(
                    w.get("correlation_time_s", 3.0),
                    source,
                    f"{field}.correlation_time_s",
                    positive=True,
                ),
            )
        )
    return tuple(out)


def load_study(config: dict[str, Any], source: str, root: Path) -> Study:
    """Check ``config`` (from ``source``) and expand it; relative paths are under ``root``."""
    if not isinstance(config, dict):
        raise StudyConfigError(f"{source}: expected a mapping")
    _unknown(config, TOP_KEYS, source, "")
    missions = config.get("missions")
    if not isinstance(missions, dict) or not missions:
        raise StudyConfigError(f"{_where(source, 'missions')}: expected a non-empty mapping")
    axes = tuple(_mission(str(n), d, config, root, source) for n, d in missions.items())
    cases = tuple(
        Case(m, n, s, h)
        for m in axes
        for h in m.horizons_s
        for s in m.separations_m
        for n in m.fleets
    )
    flights = config.get("flights") or {}
    if not isinstance(flights, dict):
        raise StudyConfigError(f"{_where(source, 'flights')}: expected a mapping")
    _unknown(flights, {"winds", "seeds"}, source, "flights.")
    winds = _winds(flights, source)
    seeds = _integers(flights["seeds"], source, "flights.seeds", 0) if winds else ()
    options = config.get("options") or {}
    if not isinstance(options, dict):
        raise StudyConfigError(f"{_where(source, 'options')}: expected a mapping")
    _unknown(options, set(OPTION_STAGES), source, "options.")
    opts: dict[str, tuple[str, ...]] = {}
    for stage in OPTION_STAGES:
        value = options.get(stage) or []
        if not isinstance(value, list) or not all(isinstance(v, (str, int, float)) for v in value):
            raise StudyConfigError(
                f"{_where(source, 'options.' + stage)}: expected a list of CLI arguments"
            )
        opts[stage] = tuple(str(v) for v in value)
    out = Path(str(config.get("out") or "scripts/study/out"))
    python = config.get("python")
    return Study(
        cli=str(config.get("stlmission") or "stlmission"),
        python=str(python) if python else None,
        out=out if out.is_absolute() else root / out,
        missions=axes,
        cases=cases,
        winds=winds,
        seeds=seeds,
        options=opts,
    )


# Wall seconds per drone x task x 300 s of horizon, measured on this project's loaded 2-core
# machine in the NREL-5MW study (refine 11-13 s at 1 x 13 tasks and 63 s at 4 x 13 with a
# 600 s horizon; report 5-19 s; allocate 2-15 s), and peak memory (a 4-drone flight with 5
# replans: 363 MB). The request is this times a safety factor, at least 5 minutes: a
# cluster kills a job that outlives its request, and other machines and missions differ.
# It is sized for a job with a core of its own: on this machine at a load of 13-16 on 2
# cores refine ran at up to 5 s per unit, past the request (a retry asks for twice).
_SECONDS_PER_UNIT = {"targets": 0.02, "allocate": 0.15, "refine": 0.6, "report": 0.6}
_SAFETY = 5.0
_BASE_MEMORY_MB = {"targets": 400, "allocate": 400, "refine": 500, "report": 400}
_MEMORY_MB_PER_UNIT = {"targets": 0.0, "allocate": 1.0, "refine": 3.0, "report": 1.0}


def _units(case: Case) -> float:
    """Drones x tasks x (samples / 300): what the optimiser's size grows with."""
    samples = case.horizon_s / case.mission.sample_period_s
    return case.drones * max(case.mission.tasks, 1) * samples / 300.0


def runtime_minutes(stage: str, case: Case, max_replans: int = 5) -> int:
    """Runtime request (minutes) of one stage of ``case``; a flight (``simulate``) may
    replan up to ``max_replans`` times, each at most a refine of the rest of the plan."""
    if stage == "simulate":
        seconds = (max_replans + 1) * _SECONDS_PER_UNIT["refine"] * _units(case)
    else:
        seconds = _SECONDS_PER_UNIT[stage] * _units(case)
    return max(5, math.ceil(_SAFETY * (seconds + 5.0) / 60.0))


def memory_mb(stage: str, case: Case) -> int:
    """Memory request (MB) of one stage of ``case``."""
    key = "refine" if stage == "simulate" else stage
    return int(
        100 * math.ceil((_BASE_MEMORY_MB[key] + _MEMORY_MB_PER_UNIT[key] * _units(case)) / 100)
    )
